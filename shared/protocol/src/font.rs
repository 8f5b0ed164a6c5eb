//! The TrueType font that figures and videos are drawn with (plotters' `ab_glyph` backend, so no
//! fontconfig is linked): DejaVu Sans from Debian's fonts-dejavu-core (scripts/setup.sh installs
//! it), or the file named by $PLAYROOM_FONT. Read once per process and kept for its lifetime, as
//! plotters holds a `&'static` to the bytes.

use std::path::PathBuf;
use std::sync::OnceLock;

const FONT_FILES: [&str; 3] =
    ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf", "/usr/share/fonts/TTF/DejaVuSans.ttf"];

/// The font file's bytes, or why there are none (naming every place looked at and the way out).
pub fn bytes() -> Result<&'static [u8], String> {
    static BYTES: OnceLock<Result<&'static [u8], String>> = OnceLock::new();
    BYTES
        .get_or_init(|| {
            let candidates: Vec<PathBuf> =
                std::env::var_os("PLAYROOM_FONT").map(PathBuf::from).into_iter().chain(FONT_FILES.iter().map(PathBuf::from)).collect();
            let path = candidates.iter().find(|p| p.is_file()).ok_or_else(|| {
                format!("no font file found (tried {candidates:?}); install fonts-dejavu-core or set PLAYROOM_FONT to a .ttf")
            })?;
            let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
            Ok(&*Box::leak(bytes.into_boxed_slice()))
        })
        .clone()
}

/// Register the font with plotters under `family` (once per process), so charts and drawings name
/// it in their text styles.
pub fn register_with_plotters(family: &'static str) -> Result<(), String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(family, plotters::style::FontStyle::Normal, bytes()?)
                .map_err(|_| "the font file is not a usable font".to_string())
        })
        .clone()
}
