//! A RAM model of NOR flash with power-cut injection (tests and the twin).

use super::{Flash, FlashError, SECTOR_SIZE, STORE_SIZE, WRITE_ALIGN};

/// Where the next power cut happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cut {
    /// After this many bytes have been programmed (counted over all writes since the cut
    /// was armed): that byte is torn (an arbitrary subset of its 1 → 0 transitions happen),
    /// nothing after it is written, and the flash is dead until [`RamFlash::power_on`].
    AfterBytes(usize),
    /// In the middle of the n-th erase (0-based, since the cut was armed): every byte of the
    /// sector is left with arbitrary bits, and the flash is dead until [`RamFlash::power_on`].
    InErase(usize),
}

/// NOR flash in RAM: [`STORE_SIZE`] bytes, erased (`0xFF`) when created.
///
/// Writes AND into the old contents like real NOR; in strict mode a write that would turn
/// a 0 into a 1 is refused with [`FlashError::NotErased`] instead (to prove a user never
/// relies on it). Writes must be [`WRITE_ALIGN`]-aligned in offset and length.
#[derive(Clone)]
pub struct RamFlash {
    data: [u8; STORE_SIZE],
    strict: bool,
    cut: Option<Cut>,
    dead: bool,
    written: usize,
    erases: usize,
    total_erases: u64,
    rng: u64,
}

impl core::fmt::Debug for RamFlash {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RamFlash")
            .field("strict", &self.strict)
            .field("cut", &self.cut)
            .field("dead", &self.dead)
            .field("written", &self.written)
            .field("erases", &self.erases)
            .finish_non_exhaustive()
    }
}

impl Default for RamFlash {
    fn default() -> Self {
        Self::new()
    }
}

impl RamFlash {
    /// Erased flash, NOR semantics (writes AND), no cut armed.
    pub fn new() -> Self {
        RamFlash {
            data: [0xFF; STORE_SIZE],
            strict: false,
            cut: None,
            dead: false,
            written: 0,
            erases: 0,
            total_erases: 0,
            rng: 0x9E37_79B9_7F4A_7C15,
        }
    }

    /// Erased flash that refuses writes turning a 0 into a 1.
    pub fn strict() -> Self {
        RamFlash {
            strict: true,
            ..Self::new()
        }
    }

    /// Seeds the generator of the arbitrary bits a cut leaves.
    pub fn seed(&mut self, seed: u64) {
        self.rng = seed | 1;
    }

    /// Arms a power cut; counting of bytes and erases restarts now.
    pub fn arm(&mut self, cut: Cut) {
        self.cut = Some(cut);
        self.written = 0;
        self.erases = 0;
    }

    /// Power comes back: the flash answers again, no cut armed, counters reset.
    pub fn power_on(&mut self) {
        self.dead = false;
        self.cut = None;
        self.written = 0;
        self.erases = 0;
    }

    /// True after a cut happened, until [`RamFlash::power_on`].
    pub fn is_dead(&self) -> bool {
        self.dead
    }

    /// Bytes programmed since the last [`RamFlash::arm`] or [`RamFlash::power_on`].
    pub fn bytes_written(&self) -> usize {
        self.written
    }

    /// Erases since the last [`RamFlash::arm`] or [`RamFlash::power_on`].
    pub fn erases(&self) -> usize {
        self.erases
    }

    /// Erases since creation (wear).
    pub fn total_erases(&self) -> u64 {
        self.total_erases
    }

    /// The raw contents (e.g. to flip bits in a test).
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The raw contents.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    fn next_rand(&mut self) -> u64 {
        // xorshift64*
        let mut x = self.rng;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.rng = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    fn range(&self, offset: u32, len: usize) -> Result<core::ops::Range<usize>, FlashError> {
        let start = offset as usize;
        let end = start.checked_add(len).ok_or(FlashError::OutOfBounds)?;
        if end > self.data.len() {
            return Err(FlashError::OutOfBounds);
        }
        Ok(start..end)
    }
}

impl Flash for RamFlash {
    fn capacity(&self) -> usize {
        self.data.len()
    }

    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<(), FlashError> {
        if self.dead {
            return Err(FlashError::PowerCut);
        }
        let r = self.range(offset, buf.len())?;
        buf.copy_from_slice(&self.data[r]);
        Ok(())
    }

    fn write(&mut self, offset: u32, data: &[u8]) -> Result<(), FlashError> {
        if self.dead {
            return Err(FlashError::PowerCut);
        }
        if !(offset as usize).is_multiple_of(WRITE_ALIGN) || !data.len().is_multiple_of(WRITE_ALIGN)
        {
            return Err(FlashError::Unaligned);
        }
        let r = self.range(offset, data.len())?;
        if self.strict
            && self.data[r.clone()]
                .iter()
                .zip(data)
                .any(|(o, n)| n & !o != 0)
        {
            return Err(FlashError::NotErased);
        }
        for (i, &new) in r.zip(data) {
            if self.cut == Some(Cut::AfterBytes(self.written)) {
                let keep = self.next_rand() as u8;
                // Only some of the 1 -> 0 transitions of this byte happened.
                self.data[i] &= new | keep;
                self.dead = true;
                return Err(FlashError::PowerCut);
            }
            self.data[i] &= new;
            self.written += 1;
        }
        Ok(())
    }

    fn erase(&mut self, offset: u32) -> Result<(), FlashError> {
        if self.dead {
            return Err(FlashError::PowerCut);
        }
        if !(offset as usize).is_multiple_of(SECTOR_SIZE) {
            return Err(FlashError::Unaligned);
        }
        let r = self.range(offset, SECTOR_SIZE)?;
        if self.cut == Some(Cut::InErase(self.erases)) {
            for i in r {
                let x = self.next_rand();
                // Partly erased (some bits already set) or arbitrary.
                self.data[i] = if x & 0x100 != 0 {
                    self.data[i] | x as u8
                } else {
                    x as u8
                };
            }
            self.dead = true;
            self.total_erases += 1;
            return Err(FlashError::PowerCut);
        }
        self.data[r].fill(0xFF);
        self.erases += 1;
        self.total_erases += 1;
        Ok(())
    }
}
