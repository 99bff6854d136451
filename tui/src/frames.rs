//! Whole frames to the terminal: everything ratatui writes between two flushes goes out in
//! one `write_all`, wrapped in the synchronized-output markers (DEC private mode 2026), so a
//! terminal, tmux or an ssh link never shows a frame half drawn. Terminals without the mode
//! ignore the markers.

use std::io;

/// Start of a synchronized update: the terminal holds the screen until [`END`].
pub const BEGIN: &[u8] = b"\x1b[?2026h";
/// End of a synchronized update: the terminal shows the frame.
pub const END: &[u8] = b"\x1b[?2026l";

/// A writer that keeps what it is given until `flush`, then writes it as one frame.
pub struct FrameWriter<W: io::Write> {
    inner: W,
    buf: Vec<u8>,
}

impl<W: io::Write> FrameWriter<W> {
    /// Frames to `inner`.
    pub fn new(inner: W) -> Self {
        FrameWriter {
            inner,
            buf: Vec::with_capacity(1 << 16),
        }
    }
}

impl<W: io::Write> io::Write for FrameWriter<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.buf.extend_from_slice(buf);
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        if !self.buf.is_empty() {
            let mut frame = Vec::with_capacity(BEGIN.len() + self.buf.len() + END.len());
            frame.extend_from_slice(BEGIN);
            frame.extend_from_slice(&self.buf);
            frame.extend_from_slice(END);
            self.buf.clear();
            self.inner.write_all(&frame)?;
        }
        self.inner.flush()
    }
}

impl<W: io::Write> Drop for FrameWriter<W> {
    fn drop(&mut self) {
        let _ = io::Write::flush(self);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// Counts the `write` calls that reach the terminal.
    #[derive(Default)]
    struct Calls {
        bytes: Vec<u8>,
        writes: usize,
    }
    impl Write for &mut Calls {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.writes += 1;
            self.bytes.extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_frame_of_many_writes_reaches_the_terminal_in_one_write_between_the_markers() {
        let mut term = Calls::default();
        {
            let mut w = FrameWriter::new(&mut term);
            for i in 0..500 {
                write!(w, "\x1b[{i};1Hcell {i}").expect("buffered");
            }
            // Nothing is shown before the frame is complete.
            w.flush().expect("flushed");
            // An empty flush writes nothing.
            w.flush().expect("flushed");
        }
        assert_eq!(term.writes, 1);
        assert!(term.bytes.starts_with(BEGIN));
        assert!(term.bytes.ends_with(END));
        let text = String::from_utf8_lossy(&term.bytes);
        assert!(text.contains("cell 0") && text.contains("cell 499"));
    }

    #[test]
    fn what_is_left_at_drop_is_written() {
        let mut term = Calls::default();
        {
            let mut w = FrameWriter::new(&mut term);
            w.write_all(b"bye").expect("buffered");
        }
        assert_eq!(term.bytes, [BEGIN, b"bye", END].concat());
    }
}
