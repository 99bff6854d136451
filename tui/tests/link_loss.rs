//! Link loss as the station counts it: over its sliding window both ways, with counts, the
//! colour following the window (a blimp that lost frames at boot is green once its window
//! is clean), and the totals in the focus pane.

#![allow(clippy::unwrap_used)]

mod common;

use common::*;
use mochi_api::types::LossCounts;
use ratatui::style::Color;

fn counts(lost: u64, expected: u64) -> LossCounts {
    LossCounts { lost, expected }
}

/// The foreground colour of the first cell of `text` on the row of `label`.
fn colour_of(buf: &ratatui::buffer::Buffer, label: &str, text: &str) -> Option<Color> {
    let area = buf.area;
    (1..area.height).find_map(|y| {
        let line: String = (0..area.width).map(|x| buf[(x, y)].symbol()).collect();
        if !line.contains(label) || line.contains('─') {
            return None;
        }
        let col = line.find(text)?;
        let x = line[..col].chars().count() as u16;
        Some(buf[(x, y)].fg)
    })
}

#[test]
fn loss_follows_the_window_and_the_focus_pane_shows_counts_and_totals() {
    let mut a = app(8);
    snapshot(&mut a, 8, |s| {
        // blimp-02 (selected): lost a lot at boot, nothing in the last window.
        let b = &mut s.blimps[1].link;
        b.rx_loss = 0.0;
        b.tx_loss = 0.0;
        b.rx_window = counts(0, 100);
        b.tx_window = counts(0, 20);
        b.rx_total = counts(412, 3000);
        b.tx_total = counts(9, 600);
        // blimp-03: losing now.
        let c = &mut s.blimps[2].link;
        c.rx_loss = 0.3;
        c.tx_loss = 0.05;
        c.rx_window = counts(30, 100);
        c.tx_window = counts(1, 20);
    });
    let s = render(&a, 80, 24);
    assert!(
        s.contains("loss 10 s rx 0/100 tx 0/20  total rx 412/3000 tx 9/600"),
        "{s}"
    );
    let buf = render_buffer(&a, 80, 24);
    assert_eq!(
        colour_of(&buf, "blimp-02", "0% "),
        Some(Color::Green),
        "{s}"
    );
    assert_eq!(colour_of(&buf, "blimp-03", "30%"), Some(Color::Red), "{s}");
    insta::assert_snapshot!(s);

    // On a wide terminal each row has the counts both ways.
    let wide = render(&a, 160, 40);
    assert!(wide.contains("rx 30/100 tx 1/20"), "{wide}");
    assert!(wide.contains("rx 0/100 tx 0/20"), "{wide}");
    let buf = render_buffer(&a, 160, 40);
    assert_eq!(
        colour_of(&buf, "blimp-03", "rx 30/100"),
        Some(Color::Red),
        "{wide}"
    );
}
