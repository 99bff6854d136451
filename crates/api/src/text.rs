//! Words every client prints the same way: byte counts, and what a program says about the
//! recording it has just finished.

use crate::types::RecordingStatus;

/// A byte count as `845 B`, `12.3 kB`, `4.1 MB`, `1.20 GB`.
pub fn human_bytes(b: u64) -> String {
    let f = b as f64;
    if b < 1_000 {
        format!("{b} B")
    } else if b < 1_000_000 {
        format!("{:.1} kB", f / 1e3)
    } else if b < 1_000_000_000 {
        format!("{:.1} MB", f / 1e6)
    } else {
        format!("{:.2} GB", f / 1e9)
    }
}

/// The line `mochi station` and `mochi console --sim` print when they close their recording:
/// its path, size, message count and the command that replays it (or why it stopped).
pub fn recording_closed(st: &RecordingStatus) -> String {
    let what = format!(
        "{} ({}, {} messages)",
        st.path,
        human_bytes(st.bytes),
        st.messages
    );
    match &st.error {
        Some(e) => format!(
            "recording {what} stopped early: {e}; replay what it holds with `mochi replay {}`",
            st.path
        ),
        None => format!("recorded {what}; replay it with `mochi replay {}`", st.path),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_counts_in_their_unit() {
        assert_eq!(human_bytes(845), "845 B");
        assert_eq!(human_bytes(12_345), "12.3 kB");
        assert_eq!(human_bytes(4_100_000), "4.1 MB");
        assert_eq!(human_bytes(1_200_000_000), "1.20 GB");
    }

    #[test]
    fn the_closed_recording_line_names_path_size_and_replay_command() {
        let st = RecordingStatus {
            path: "recordings/mochi-20261224-120000.mcap".into(),
            bytes: 2_000_000,
            messages: 1234,
            ..Default::default()
        };
        assert_eq!(
            recording_closed(&st),
            "recorded recordings/mochi-20261224-120000.mcap (2.0 MB, 1234 messages); \
             replay it with `mochi replay recordings/mochi-20261224-120000.mcap`"
        );
        let failed = RecordingStatus {
            error: Some("No space left on device".into()),
            ..st
        };
        assert!(recording_closed(&failed).contains("stopped early: No space left on device"));
    }
}
