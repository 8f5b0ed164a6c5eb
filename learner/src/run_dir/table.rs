//! A run's CSV tables, read and written through the `csv` crate. One rule for rows a crash cut
//! short: a row is complete when its newline is written and it has every column; readers skip
//! anything less (and `rows` reports it), and a writer that opens the file again first cuts an
//! unterminated last line off, so a new row never continues a torn one.

use std::io::Write;
use std::path::Path;

/// A cell of a number column: six decimals, or empty for a value that is not finite (a loss the
/// variant does not have, a rate before it can be measured).
pub fn cell(v: f64) -> String {
    if v.is_finite() { format!("{v:.6}") } else { String::new() }
}

/// One CSV line (fields and the newline), as appended to a table.
pub fn line<I, F>(fields: I) -> Vec<u8>
where
    I: IntoIterator<Item = F>,
    F: AsRef<[u8]>,
{
    let mut writer = csv::WriterBuilder::new().from_writer(Vec::new());
    writer.write_record(fields).expect("writing to memory");
    writer.into_inner().expect("writing to memory")
}

fn invalid(path: &Path, e: csv::Error) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{}: {e}", path.display()))
}

/// A table as read: its header, its complete rows, and what was not a row.
struct Read {
    header: csv::StringRecord,
    rows: Vec<csv::StringRecord>,
    /// Line numbers (from 1, the header's) of terminated lines with too few or too many fields.
    short: Vec<u64>,
}

/// Bytes up to and with the last newline: an unterminated last line is not a row yet.
fn terminated(bytes: &[u8]) -> &[u8] {
    bytes.iter().rposition(|&b| b == b'\n').map_or(&bytes[..0], |end| &bytes[..=end])
}

fn read(path: &Path) -> std::io::Result<Read> {
    let bytes = std::fs::read(path).map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))?;
    let mut reader = csv::ReaderBuilder::new().flexible(true).trim(csv::Trim::All).from_reader(terminated(&bytes));
    let header = reader.headers().map_err(|e| invalid(path, e))?.clone();
    let (mut rows, mut short) = (Vec::new(), Vec::new());
    for record in reader.records().filter_map(Result::ok) {
        if record.len() == header.len() {
            rows.push(record);
        } else {
            short.push(record.position().map_or(0, |p| p.line()));
        }
    }
    Ok(Read { header, rows, short })
}

/// The complete rows of the CSV at `path` under its header. A missing file is an error.
pub fn records(path: &Path) -> std::io::Result<(csv::StringRecord, Vec<csv::StringRecord>)> {
    read(path).map(|r| (r.header, r.rows))
}

/// The complete rows of `path` as `R` (serde, by column name), the header, and the line numbers
/// (from 1, the header's) of terminated lines that are not `R` rows (wrong field count, a value
/// that does not parse).
pub fn rows<R: serde::de::DeserializeOwned>(path: &Path) -> std::io::Result<(Vec<R>, csv::StringRecord, Vec<u64>)> {
    let Read { header, rows: records, mut short } = read(path)?;
    let mut rows = Vec::with_capacity(records.len());
    for record in &records {
        match record.deserialize(Some(&header)) {
            Ok(row) => rows.push(row),
            Err(_) => short.push(record.position().map_or(0, |p| p.line())),
        }
    }
    short.sort_unstable();
    Ok((rows, header, short))
}

/// A CSV table as named columns of numbers (an empty or unparsable cell is NaN), for the figures
/// and reports that read a run's tables by column name.
#[derive(Debug, Default, Clone)]
pub struct Table {
    names: Vec<String>,
    columns: Vec<Vec<f64>>,
}

impl Table {
    pub fn read(path: &Path) -> std::io::Result<Table> {
        let (header, records) = records(path)?;
        let mut columns = vec![Vec::with_capacity(records.len()); header.len()];
        for record in &records {
            for (column, cell) in columns.iter_mut().zip(record.iter()) {
                column.push(cell.parse().unwrap_or(f64::NAN));
            }
        }
        Ok(Table { names: header.iter().map(str::to_string).collect(), columns })
    }

    /// A table of the given columns, all of one length.
    pub fn from_columns<'a>(columns: impl IntoIterator<Item = (&'a str, Vec<f64>)>) -> Table {
        let (names, columns): (Vec<String>, Vec<Vec<f64>>) = columns.into_iter().map(|(n, c)| (n.to_string(), c)).unzip();
        assert!(columns.windows(2).all(|w| w[0].len() == w[1].len()), "columns of one table have one length");
        Table { names, columns }
    }

    /// As `read`, but a missing or unreadable file is an empty table.
    pub fn read_or_empty(path: &Path) -> Table {
        Table::read(path).unwrap_or_default()
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.names.iter().position(|n| n == name).map(|i| self.columns[i].as_slice())
    }

    /// The finite values of column `name`, in row order (none if the table lacks the column).
    pub fn finite(&self, name: &str) -> Vec<f64> {
        self.column(name).unwrap_or_default().iter().copied().filter(|v| v.is_finite()).collect()
    }

    /// The value in row `row` of column `name`, if the column exists and the value is finite.
    pub fn get(&self, row: usize, name: &str) -> Option<f64> {
        self.column(name)?.get(row).copied().filter(|v| v.is_finite())
    }

    /// Column names containing every one of `words`, sorted.
    pub fn matching(&self, words: &[&str]) -> Vec<String> {
        let mut names: Vec<String> = self.names.iter().filter(|k| words.iter().all(|w| k.contains(w))).cloned().collect();
        names.sort();
        names
    }

    /// The rows in order of column `name` (stable; rows without a value first).
    pub fn sorted_by(&self, name: &str) -> Table {
        let Some(key) = self.column(name) else { return self.clone() };
        let mut order: Vec<usize> = (0..self.len()).collect();
        order.sort_by(|&a, &b| key[b].is_nan().cmp(&key[a].is_nan()).then(key[a].total_cmp(&key[b])));
        let columns = self.columns.iter().map(|c| order.iter().map(|&i| c[i]).collect()).collect();
        Table { names: self.names.clone(), columns }
    }

    /// The last `n` rows (all of them if there are fewer).
    pub fn tail(&self, n: usize) -> Table {
        let from = self.len().saturating_sub(n);
        Table { names: self.names.clone(), columns: self.columns.iter().map(|c| c[from..].to_vec()).collect() }
    }
}

/// A table appended to row by row (validation.csv, losses.csv): the header is written when the
/// file is new or empty, and a resumed run appends to the rows it finds.
pub struct Appender {
    file: std::io::BufWriter<std::fs::File>,
}

impl Appender {
    pub fn open(path: &Path, header: &[&str]) -> std::io::Result<Appender> {
        cut_unterminated_tail(path)?;
        let fresh = std::fs::metadata(path).map(|m| m.len() == 0).unwrap_or(true);
        let mut file = std::io::BufWriter::new(std::fs::OpenOptions::new().create(true).append(true).open(path)?);
        if fresh {
            file.write_all(&line(header))?;
        }
        Ok(Appender { file })
    }

    pub fn append<I, F>(&mut self, fields: I) -> std::io::Result<()>
    where
        I: IntoIterator<Item = F>,
        F: AsRef<[u8]>,
    {
        self.file.write_all(&line(fields))
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

/// Cut an unterminated last line (a row a crash left half-written) off the file at `path`, if it
/// has one; a missing file is left missing. Reads back from the end only as far as the last
/// newline: losses.csv of a long run is large.
fn cut_unterminated_tail(path: &Path) -> std::io::Result<()> {
    use std::io::{Read as _, Seek, SeekFrom};
    let mut file = match std::fs::OpenOptions::new().read(true).write(true).open(path) {
        Ok(file) => file,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
    };
    let len = file.metadata()?.len();
    let mut end = len;
    let mut chunk = vec![0u8; 64 * 1024];
    let keep = loop {
        if end == 0 {
            break 0;
        }
        let start = end.saturating_sub(chunk.len() as u64);
        let part = &mut chunk[..(end - start) as usize];
        file.seek(SeekFrom::Start(start))?;
        file.read_exact(part)?;
        if let Some(i) = part.iter().rposition(|&b| b == b'\n') {
            break start + i as u64 + 1;
        }
        end = start;
    };
    if keep < len {
        tracing::warn!(path = %path.display(), bytes = len - keep, "cutting off an unterminated last line");
        file.set_len(keep)?;
    }
    Ok(())
}

/// Rewrite the CSV at `path` (first column `update`) with only the rows of updates up to
/// `through`, under `header` (columns the old file lacks are left empty, so a run directory of an
/// older version gains the new columns; columns it has that `header` lacks are dropped). The file
/// is replaced atomically. Returns the `wall_s` of the last row kept, if the file has that column.
/// A missing file is created with the header alone.
pub fn keep_rows_through(path: &Path, through: u64, header: &[String]) -> std::io::Result<Option<f64>> {
    let mut kept: Vec<Vec<String>> = Vec::new();
    if path.exists() {
        let (old, records) = records(path)?;
        let index: Vec<Option<usize>> = header.iter().map(|c| old.iter().position(|o| o == c)).collect();
        for record in &records {
            let Some(update) = record.get(0).and_then(|u| u.parse::<u64>().ok()) else { continue };
            if update <= through {
                kept.push(index.iter().map(|i| i.and_then(|i| record.get(i)).unwrap_or("").to_string()).collect());
            }
        }
    }
    let wall = header.iter().position(|c| c == super::col::WALL_S);
    let last_wall_s = wall.and_then(|w| kept.last()?.get(w)?.parse().ok());
    let mut bytes = line(header);
    for row in &kept {
        bytes.extend(line(row));
    }
    protocol::atomic::write(path, &bytes)?;
    Ok(last_wall_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_torn_last_row_is_not_a_row() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(&path, "update,loss\n1,0.5\n2,0.4\n3,0.\n4").unwrap();
        let t = Table::read(&path).unwrap();
        assert_eq!(t.column("update").unwrap(), [1.0, 2.0, 3.0], "the unterminated `4` waits for its newline");
        std::fs::write(&path, "update,loss\n1,0.5\n2\n3,0.3\n").unwrap();
        assert_eq!(Table::read(&path).unwrap().column("update").unwrap(), [1.0, 3.0], "a short row is skipped");
    }

    #[test]
    fn empty_cells_are_nan_and_get_skips_them() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        let mut a = Appender::open(&path, &["update", "loss"]).unwrap();
        a.append(["2".to_string(), cell(f64::NAN)]).unwrap();
        a.append(["1".to_string(), cell(0.25)]).unwrap();
        a.flush().unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "update,loss\n2,\n1,0.250000\n");
        let t = Table::read(&path).unwrap().sorted_by("update");
        assert_eq!((t.len(), t.get(0, "loss"), t.get(1, "loss"), t.get(0, "nope")), (2, Some(0.25), None, None));
        assert_eq!(t.tail(1).column("update").unwrap(), [2.0]);
        // Opened again, the header is not written twice.
        Appender::open(&path, &["update", "loss"]).unwrap().append(["3", "0.1"]).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "update,loss\n2,\n1,0.250000\n3,0.1\n");
    }

    #[test]
    fn rows_parse_by_column_name_and_count_the_bad_ones() {
        #[derive(serde::Deserialize, Debug, PartialEq)]
        struct R {
            loss: f64,
            update: u64,
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(&path, "update,loss\n1,0.5\nx,0.4\n3,0.3\n").unwrap();
        let (parsed, _, bad) = rows::<R>(&path).unwrap();
        assert_eq!((parsed, bad), (vec![R { loss: 0.5, update: 1 }, R { loss: 0.3, update: 3 }], vec![3]));
        std::fs::write(&path, "update,loss\n1,0.5\n2\n3,0.3\n4,0.").unwrap();
        assert_eq!(rows::<R>(&path).unwrap().2, vec![3], "a short line is reported, an unterminated one waits");
    }

    #[test]
    fn a_writer_never_continues_a_torn_row() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(&path, "update,loss\n1,0.5\n2").unwrap();
        Appender::open(&path, &["update", "loss"]).unwrap().append(["30", "0.25"]).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "update,loss\n1,0.5\n30,0.25\n", "not update 230");
        // A torn tail longer than the chunk the cut reads back in, and a file without any newline.
        std::fs::write(&path, format!("update,loss\n1,0.5\n{}", "9".repeat(200_000))).unwrap();
        Appender::open(&path, &["update", "loss"]).unwrap().append(["2", "0.4"]).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "update,loss\n1,0.5\n2,0.4\n");
        std::fs::write(&path, "upd").unwrap();
        Appender::open(&path, &["update", "loss"]).unwrap().append(["1", "0.5"]).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "update,loss\n1,0.5\n", "a torn header is cut and written again");
    }
}
