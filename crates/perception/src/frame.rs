//! Borrowed camera frames: RGB565 or RGB888, any size, optional row stride.

use crate::lab;

/// Pixel storage of a [`Frame`].
#[derive(Clone, Copy, Debug)]
pub enum Pixels<'a> {
    /// One `u16` per pixel, R in bits 15..11, G in 10..5, B in 4..0 (OpenMV's RGB565 after
    /// byte order is resolved).
    Rgb565(&'a [u16]),
    /// Three bytes per pixel, R, G, B.
    Rgb888(&'a [u8]),
}

/// Why a buffer cannot be viewed as a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// Width or height is zero.
    Empty,
    /// The stride is smaller than the width.
    StrideTooSmall,
    /// The buffer holds fewer elements than width, height and stride need.
    BufferTooSmall {
        /// Elements needed (`u16`s for RGB565, bytes for RGB888).
        needed: usize,
        /// Elements present.
        got: usize,
    },
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FrameError::Empty => write!(f, "frame has zero width or height"),
            FrameError::StrideTooSmall => write!(f, "row stride is smaller than the width"),
            FrameError::BufferTooSmall { needed, got } => {
                write!(
                    f,
                    "frame buffer too small: needs {needed} elements, has {got}"
                )
            }
        }
    }
}

/// A borrowed image: the detectors never copy or own pixels.
#[derive(Clone, Copy, Debug)]
pub struct Frame<'a> {
    pixels: Pixels<'a>,
    width: usize,
    height: usize,
    /// Row stride in pixels.
    stride: usize,
}

impl<'a> Frame<'a> {
    /// An RGB565 frame of `width × height` pixels, rows packed.
    pub fn rgb565(data: &'a [u16], width: usize, height: usize) -> Result<Self, FrameError> {
        Self::new(Pixels::Rgb565(data), width, height, width)
    }

    /// An RGB888 frame of `width × height` pixels, rows packed.
    pub fn rgb888(data: &'a [u8], width: usize, height: usize) -> Result<Self, FrameError> {
        Self::new(Pixels::Rgb888(data), width, height, width)
    }

    /// A frame with an explicit row stride (in pixels), e.g. a window into a larger buffer.
    pub fn new(
        pixels: Pixels<'a>,
        width: usize,
        height: usize,
        stride: usize,
    ) -> Result<Self, FrameError> {
        if width == 0 || height == 0 {
            return Err(FrameError::Empty);
        }
        if stride < width {
            return Err(FrameError::StrideTooSmall);
        }
        let (per_px, got) = match pixels {
            Pixels::Rgb565(d) => (1, d.len()),
            Pixels::Rgb888(d) => (3, d.len()),
        };
        let needed = ((height - 1) * stride + width) * per_px;
        if got < needed {
            return Err(FrameError::BufferTooSmall { needed, got });
        }
        Ok(Frame {
            pixels,
            width,
            height,
            stride,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixel storage.
    pub fn pixels(&self) -> Pixels<'a> {
        self.pixels
    }

    /// Row stride in pixels.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// 8-bit sRGB of pixel (x, y); `None` outside the frame.
    pub fn rgb(&self, x: usize, y: usize) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = y * self.stride + x;
        match self.pixels {
            Pixels::Rgb565(d) => d.get(i).map(|&p| lab::rgb565_to_rgb888(p)),
            Pixels::Rgb888(d) => d.get(i * 3..i * 3 + 3).map(|s| [s[0], s[1], s[2]]),
        }
    }

    /// Calls `f(x, packed_lab)` for pixels `x0..x1` of row `y` (packed as in
    /// [`lab::rgb565_lab_packed`]), through the table for RGB565 and the fixed-point path for
    /// RGB888. Out-of-range parts are skipped.
    #[inline]
    pub(crate) fn for_each_lab8(
        &self,
        y: usize,
        x0: usize,
        x1: usize,
        mut f: impl FnMut(usize, u32, u32, u32),
    ) {
        if y >= self.height {
            return;
        }
        let x1 = x1.min(self.width);
        if x0 >= x1 {
            return;
        }
        let start = y * self.stride;
        match self.pixels {
            Pixels::Rgb565(d) => {
                if let Some(row) = d.get(start + x0..start + x1) {
                    for (k, &p) in row.iter().enumerate() {
                        let (l, a, b) = lab::unpack(lab::rgb565_lab_packed(p));
                        f(x0 + k, l, a, b);
                    }
                }
            }
            Pixels::Rgb888(d) => {
                if let Some(row) = d.get((start + x0) * 3..(start + x1) * 3) {
                    for (k, c) in row.chunks_exact(3).enumerate() {
                        let (l, a, b) = lab::srgb_to_lab8(c[0], c[1], c[2]);
                        f(
                            x0 + k,
                            l.clamp(0, 1023) as u32,
                            (a + 1024).clamp(0, 2047) as u32,
                            (b + 1024).clamp(0, 2047) as u32,
                        );
                    }
                }
            }
        }
    }

    /// Writes the luma of row `y`, pixels `0..width`, into `out` (which must hold `width`).
    pub(crate) fn luma_row(&self, y: usize, out: &mut [u8]) {
        let start = y * self.stride;
        let w = self.width.min(out.len());
        match self.pixels {
            Pixels::Rgb565(d) => {
                if let Some(row) = d.get(start..start + w) {
                    for (o, &p) in out.iter_mut().zip(row) {
                        let [r, g, b] = lab::rgb565_to_rgb888(p);
                        *o = lab::luma(r, g, b);
                    }
                }
            }
            Pixels::Rgb888(d) => {
                if let Some(row) = d.get(start * 3..(start + w) * 3) {
                    for (o, c) in out.iter_mut().zip(row.chunks_exact(3)) {
                        *o = lab::luma(c[0], c[1], c[2]);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn rejects_short_buffers_and_bad_strides() {
        let d = [0u16; 10];
        assert_eq!(Frame::rgb565(&d, 0, 3).err(), Some(FrameError::Empty));
        assert_eq!(
            Frame::rgb565(&d, 4, 3).err(),
            Some(FrameError::BufferTooSmall {
                needed: 12,
                got: 10
            })
        );
        assert_eq!(
            Frame::new(Pixels::Rgb565(&d), 4, 2, 3).err(),
            Some(FrameError::StrideTooSmall)
        );
        let b = [0u8; 12];
        assert!(Frame::rgb888(&b, 2, 2).is_ok());
        assert!(Frame::rgb888(&b, 3, 2).is_err());
    }

    #[test]
    fn stride_windows_read_the_right_pixels() {
        let mut d = [0u16; 20];
        d[5 + 2] = 0xF800; // row 1, x 2 in a stride-5 buffer
        let f = Frame::new(Pixels::Rgb565(&d), 3, 4, 5).unwrap();
        assert_eq!(f.rgb(2, 1), Some([255, 0, 0]));
        assert_eq!(f.rgb(3, 1), None);
    }
}
