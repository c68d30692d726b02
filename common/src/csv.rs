//! The one CSV writer: a header, then rows of cells, comma-separated, one
//! line each. Cells are written as given (the workspace writes numbers and
//! plain names, never commas or quotes); [`Num`] writes an unknown value
//! (NaN) as an empty cell.

use core::fmt::{Display, Write};
use std::string::String;

/// A table being written.
#[derive(Clone, Debug)]
pub struct Csv {
    text: String,
    columns: usize,
}

impl Csv {
    pub fn new(header: &[&str]) -> Self {
        let mut text = header.join(",");
        text.push('\n');
        Self { text, columns: header.len() }
    }

    /// One row; exactly one cell per column.
    pub fn row<D: Display>(&mut self, cells: impl IntoIterator<Item = D>) {
        let mut n = 0;
        for (i, c) in cells.into_iter().enumerate() {
            if i > 0 {
                self.text.push(',');
            }
            let _ = write!(self.text, "{c}");
            n += 1;
        }
        debug_assert_eq!(n, self.columns, "a row of {n} cells under {} columns", self.columns);
        self.text.push('\n');
    }

    pub fn finish(self) -> String {
        self.text
    }
}

/// A number in a cell: shortest round-trip form, or `digits` after the
/// point; empty when NaN (unknown).
#[derive(Clone, Copy, Debug)]
pub struct Num(pub f64, pub Option<usize>);

impl Display for Num {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match (self.0.is_nan(), self.1) {
            (true, _) => Ok(()),
            (false, Some(d)) => write!(f, "{:.*}", d, self.0),
            (false, None) => write!(f, "{}", self.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_is_a_header_and_one_line_per_row_with_unknowns_empty() {
        let mut t = Csv::new(&["time_s", "roll_rad", "name"]);
        t.row([Num(0.01, None).to_string(), Num(f64::NAN, None).to_string(), "pid".into()]);
        t.row([Num(0.02, Some(3)).to_string(), Num(-0.5, Some(1)).to_string(), "lqr".into()]);
        assert_eq!(t.finish(), "time_s,roll_rad,name\n0.01,,pid\n0.020,-0.5,lqr\n");
    }
}
