//! The CLI's tables (`mochi blimp status`, `param list`, `roster list`, results): drawn by
//! comfy-table, so columns line up whatever the values' lengths; on a terminal, cells wrap
//! within their column to fit its width; piped, rows are not wrapped.

use comfy_table::{CellAlignment, ContentArrangement, Table, presets};

use crate::out::outln;

/// A borderless table with `header`; the columns whose index is in `right` are right-aligned
/// (numbers). `width`: the terminal's width to fit (`None`: as wide as the content, or the
/// terminal's width when standard output is one).
pub fn new(header: &[&str], right: &[usize], width: Option<u16>) -> Table {
    let mut t = Table::new();
    t.load_preset(presets::NOTHING)
        .set_content_arrangement(ContentArrangement::Dynamic)
        .set_header(header.to_vec());
    if let Some(w) = width {
        t.set_width(w);
    }
    for &i in right {
        if let Some(c) = t.column_mut(i) {
            c.set_cell_alignment(CellAlignment::Right);
        }
    }
    for c in t.column_iter_mut() {
        c.set_padding((0, 2));
    }
    t
}

/// The table's lines, trailing spaces removed.
pub fn lines(t: &Table) -> Vec<String> {
    t.lines().map(|l| l.trim_end().to_string()).collect()
}

/// Print the table on standard output (quietly ending on a closed pipe).
pub fn print(t: &Table) {
    for l in lines(t) {
        outln!("{l}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where each header word starts in the header line.
    fn starts(header: &str, words: &[&str]) -> Vec<usize> {
        words
            .iter()
            .map(|w| header.find(w).expect("header word"))
            .collect()
    }

    #[test]
    fn columns_line_up_whatever_the_lengths_and_the_width() {
        for width in [40u16, 60, 80, 200] {
            let mut t = new(&["name", "value", "unit"], &[1], Some(width));
            t.add_row(vec!["a", "1", "m"]);
            t.add_row(vec!["a-much-longer-name", "123456.5", "m/s"]);
            t.add_row(vec!["02:4d:42:00:00:07", "-0.25", "rad/s"]);
            let ls = lines(&t);
            let s = starts(&ls[0], &["name", "unit"]);
            for l in &ls[1..] {
                // The unit column starts at the same place on every row.
                let unit = l.rfind(' ').map(|i| i + 1).unwrap_or(0);
                assert_eq!(unit, s[1], "width {width}:\n{}", ls.join("\n"));
                assert!(l.chars().count() <= usize::from(width), "{l:?}");
            }
            // Right-aligned numbers end in the same column.
            let ends: Vec<usize> = ls[1..]
                .iter()
                .map(|l| {
                    let v = l.split_whitespace().nth(1).unwrap_or("");
                    l.find(v).unwrap_or(0) + v.len()
                })
                .collect();
            assert!(ends.windows(2).all(|w| w[0] == w[1]), "{ls:?}");
        }
    }
}
