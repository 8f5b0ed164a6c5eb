//! The run's curves for the page, read from metrics.csv as it grows: only the bytes appended since
//! the last look are parsed, and a file that shrank (a resumed learner drops the rows past its
//! checkpoint) is read again from the start.

use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

use serde::Serialize;

use crate::run_dir::{self, PAGE_CURVES};

/// Points per curve sent to the page at most; longer runs are thinned evenly.
const MAX_POINTS: usize = 1500;

pub struct Curves {
    path: PathBuf,
    /// Bytes parsed so far (whole lines only).
    offset: u64,
    /// For `update` and each of [`PAGE_CURVES`], its index in the file's header.
    columns: Option<Vec<Option<usize>>>,
    /// `update` then each curve, one value per row.
    series: Vec<Vec<f64>>,
}

/// What the page receives: the curves' names and their thinned points.
#[derive(Debug, Serialize, PartialEq)]
pub struct CurvesReply {
    pub names: Vec<&'static str>,
    /// `update` first, then each curve (NaN as null).
    pub series: Vec<Vec<Option<f64>>>,
    pub rows: usize,
}

impl Curves {
    pub fn new(run_dir: &std::path::Path) -> Curves {
        Curves { path: run_dir.join(run_dir::METRICS_CSV), offset: 0, columns: None, series: vec![Vec::new(); PAGE_CURVES.len() + 1] }
    }

    /// Parse what was appended since the last call.
    pub fn refresh(&mut self) -> std::io::Result<()> {
        let Ok(mut file) = std::fs::File::open(&self.path) else { return Ok(()) };
        if file.metadata()?.len() < self.offset {
            *self = Curves::new(self.path.parent().unwrap_or(std::path::Path::new(".")));
        }
        file.seek(SeekFrom::Start(self.offset))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)?;
        let Some(end) = bytes.iter().rposition(|&b| b == b'\n') else { return Ok(()) };
        self.offset += end as u64 + 1;
        let mut reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).from_reader(&bytes[..=end]);
        for record in reader.records() {
            let record = record.map_err(std::io::Error::other)?;
            let Some(columns) = &self.columns else {
                let index = |name: &str| record.iter().position(|c| c == name);
                self.columns = Some(std::iter::once(run_dir::col::UPDATE).chain(PAGE_CURVES.iter().copied()).map(index).collect());
                continue;
            };
            for (series, column) in self.series.iter_mut().zip(columns) {
                series.push(column.and_then(|i| record.get(i)).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN));
            }
        }
        Ok(())
    }

    /// The curves so far, at most [`MAX_POINTS`] each.
    pub fn reply(&self) -> CurvesReply {
        let rows = self.series[0].len();
        let stride = rows.div_ceil(MAX_POINTS).max(1);
        let thin = |s: &Vec<f64>| -> Vec<Option<f64>> {
            let mut points: Vec<Option<f64>> = s.iter().step_by(stride).map(|v| v.is_finite().then_some(*v)).collect();
            // Always end on the newest row, so the page's last point is where the run stands.
            if rows > 0 && !(rows - 1).is_multiple_of(stride) {
                points.push(s[rows - 1].is_finite().then_some(s[rows - 1]));
            }
            points
        };
        CurvesReply {
            names: std::iter::once(run_dir::col::UPDATE).chain(PAGE_CURVES.iter().copied()).collect(),
            series: self.series.iter().map(thin).collect(),
            rows,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn appended_rows_are_read_once_and_a_shrunk_file_from_the_start() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(run_dir::METRICS_CSV);
        let header = format!("update,wall_s,{}\n", PAGE_CURVES.join(","));
        let row = |u: u32| format!("{u},{u}.5,{}\n", PAGE_CURVES.iter().map(|_| "0.25").collect::<Vec<_>>().join(","));
        std::fs::write(&path, format!("{header}{}{}", row(1), row(2))).unwrap();
        let mut curves = Curves::new(dir.path());
        curves.refresh().unwrap();
        assert_eq!(curves.reply().series[0], [Some(1.0), Some(2.0)]);
        // Half a row is left for the next look.
        std::fs::write(&path, format!("{header}{}{}{}3,3.5", row(1), row(2), row(3))).unwrap();
        curves.refresh().unwrap();
        assert_eq!(curves.reply().rows, 3);
        assert_eq!(curves.reply().series[1], [Some(0.25); 3]);
        std::fs::write(&path, format!("{header}{}", row(1))).unwrap();
        curves.refresh().unwrap();
        assert_eq!(curves.reply().series[0], [Some(1.0)], "a resumed run's rows replace the old ones");
    }

    #[test]
    fn long_runs_are_thinned_and_end_on_the_newest_row() {
        let dir = tempfile::tempdir().unwrap();
        let mut text = format!("update,{}\n", PAGE_CURVES.join(","));
        for u in 1..=4001 {
            text += &format!("{u}{}\n", ",".repeat(PAGE_CURVES.len()));
        }
        std::fs::write(dir.path().join(run_dir::METRICS_CSV), text).unwrap();
        let mut curves = Curves::new(dir.path());
        curves.refresh().unwrap();
        let reply = curves.reply();
        assert!(reply.series[0].len() <= MAX_POINTS + 1, "{}", reply.series[0].len());
        assert_eq!(reply.series[0].last(), Some(&Some(4001.0)));
        assert_eq!(reply.series[1][0], None, "empty cells are gaps");
    }
}
