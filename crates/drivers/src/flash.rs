//! A region of an `embedded-storage` NOR flash as mochi-blimp's [`Flash`].
//!
//! The firmware gives the region's start and length on the chip flash (for the blimp, a
//! `data` partition the partition table reserves; see `docs/hardware.md`), and the store
//! sees a flash of that size starting at offset 0. Offsets are bounds-checked against the
//! region so the store can never touch the bootloader, the partition table or the app.
//! Reads of any alignment are served through an aligned bounce buffer, because esp-storage
//! reads whole 4-byte words.

use embedded_storage::nor_flash::{NorFlash, NorFlashError, NorFlashErrorKind};
use mochi_blimp::store::{Flash, FlashError, SECTOR_SIZE};

/// Largest read granularity the bounce buffer supports.
const BOUNCE: usize = 64;

/// Why a region could not be set up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RegionError {
    /// The region does not fit in the device.
    OutOfDevice,
    /// The start or length is not a multiple of the store's 4096-byte sector, or the
    /// device's erase size does not divide it.
    Unaligned,
    /// The device's read or write size is larger than this adapter supports.
    Unsupported,
}

/// `len` bytes of `dev` from `start`, as a [`Flash`].
#[derive(Debug)]
pub struct NorRegion<S> {
    dev: S,
    start: u32,
    len: u32,
    erases: u32,
}

fn map_err<E: NorFlashError>(e: E) -> FlashError {
    match e.kind() {
        NorFlashErrorKind::NotAligned => FlashError::Unaligned,
        NorFlashErrorKind::OutOfBounds => FlashError::OutOfBounds,
        _ => FlashError::Device,
    }
}

impl<S: NorFlash> NorRegion<S> {
    /// Checks and wraps the region.
    pub fn new(dev: S, start: u32, len: u32) -> Result<Self, RegionError> {
        let sector = SECTOR_SIZE as u32;
        if !start.is_multiple_of(sector) || !len.is_multiple_of(sector) || len == 0 {
            return Err(RegionError::Unaligned);
        }
        if S::ERASE_SIZE == 0 || !sector.is_multiple_of(S::ERASE_SIZE as u32) {
            return Err(RegionError::Unaligned);
        }
        if S::READ_SIZE > BOUNCE
            || S::WRITE_SIZE > 4
            || !4usize.is_multiple_of(S::WRITE_SIZE.max(1))
        {
            return Err(RegionError::Unsupported);
        }
        let end = start.checked_add(len).ok_or(RegionError::OutOfDevice)?;
        if end as usize > dev.capacity() {
            return Err(RegionError::OutOfDevice);
        }
        Ok(Self {
            dev,
            start,
            len,
            erases: 0,
        })
    }

    /// Sector erases issued so far (each one stalls the chip for tens of ms).
    pub fn erases(&self) -> u32 {
        self.erases
    }

    /// Gives the device back.
    pub fn release(self) -> S {
        self.dev
    }

    fn check(&self, offset: u32, len: usize) -> Result<u32, FlashError> {
        let end = u64::from(offset) + len as u64;
        if end > u64::from(self.len) {
            return Err(FlashError::OutOfBounds);
        }
        Ok(self.start + offset)
    }
}

impl<S: NorFlash> Flash for NorRegion<S> {
    fn capacity(&self) -> usize {
        self.len as usize
    }

    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<(), FlashError> {
        let abs = self.check(offset, buf.len())?;
        let rs = S::READ_SIZE.max(1) as u32;
        if abs.is_multiple_of(rs) && buf.len().is_multiple_of(rs as usize) {
            return self.dev.read(abs, buf).map_err(map_err);
        }
        // Unaligned: read whole aligned chunks and copy the wanted bytes.
        let mut done = 0usize;
        while done < buf.len() {
            let pos = abs + done as u32;
            let base = pos - pos % rs;
            let skip = (pos - base) as usize;
            let chunk = (BOUNCE / rs as usize) * rs as usize;
            let avail = self.dev.capacity().saturating_sub(base as usize);
            let take_len = chunk.min(avail - avail % rs as usize);
            if take_len <= skip {
                return Err(FlashError::OutOfBounds);
            }
            let mut bounce = [0u8; BOUNCE];
            self.dev
                .read(base, &mut bounce[..take_len])
                .map_err(map_err)?;
            let n = (take_len - skip).min(buf.len() - done);
            buf[done..done + n].copy_from_slice(&bounce[skip..skip + n]);
            done += n;
        }
        Ok(())
    }

    fn write(&mut self, offset: u32, data: &[u8]) -> Result<(), FlashError> {
        let abs = self.check(offset, data.len())?;
        let ws = S::WRITE_SIZE.max(1);
        if !(abs as usize).is_multiple_of(ws) || !data.len().is_multiple_of(ws) {
            return Err(FlashError::Unaligned);
        }
        self.dev.write(abs, data).map_err(map_err)
    }

    fn erase(&mut self, offset: u32) -> Result<(), FlashError> {
        if !(offset as usize).is_multiple_of(SECTOR_SIZE) {
            return Err(FlashError::Unaligned);
        }
        let abs = self.check(offset, SECTOR_SIZE)?;
        self.erases = self.erases.wrapping_add(1);
        self.dev
            .erase(abs, abs + SECTOR_SIZE as u32)
            .map_err(map_err)
    }
}

/// A RAM NOR flash implementing the `embedded-storage` traits with real NOR rules (writes
/// AND into the old contents, erase sets 0xFF, alignment enforced) — for host tests of
/// anything that sits on a [`NorRegion`].
#[cfg(any(test, feature = "std"))]
pub mod ram_nor {
    use embedded_storage::nor_flash::{
        ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
    };

    /// Error of [`RamNor`].
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct RamNorError(pub NorFlashErrorKind);

    impl NorFlashError for RamNorError {
        fn kind(&self) -> NorFlashErrorKind {
            self.0
        }
    }

    /// `N` bytes of NOR flash with esp-storage's geometry (read/write 4, erase 4096).
    pub struct RamNor<const N: usize> {
        /// Contents.
        pub mem: std::boxed::Box<[u8; N]>,
        /// Fail every operation with `Other` (a dead chip).
        pub fail: bool,
    }

    impl<const N: usize> RamNor<N> {
        /// Erased (all 0xFF) flash.
        pub fn new() -> Self {
            Self {
                mem: std::boxed::Box::new([0xFF; N]),
                fail: false,
            }
        }

        fn range(&self, off: u32, len: usize, align: usize) -> Result<usize, RamNorError> {
            if self.fail {
                return Err(RamNorError(NorFlashErrorKind::Other));
            }
            let o = off as usize;
            if !o.is_multiple_of(align) || !len.is_multiple_of(align) {
                return Err(RamNorError(NorFlashErrorKind::NotAligned));
            }
            if o + len > N {
                return Err(RamNorError(NorFlashErrorKind::OutOfBounds));
            }
            Ok(o)
        }
    }

    impl<const N: usize> Default for RamNor<N> {
        fn default() -> Self {
            Self::new()
        }
    }

    impl<const N: usize> ErrorType for RamNor<N> {
        type Error = RamNorError;
    }

    impl<const N: usize> ReadNorFlash for RamNor<N> {
        const READ_SIZE: usize = 4;
        fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), RamNorError> {
            let o = self.range(offset, bytes.len(), Self::READ_SIZE)?;
            bytes.copy_from_slice(&self.mem[o..o + bytes.len()]);
            Ok(())
        }
        fn capacity(&self) -> usize {
            N
        }
    }

    impl<const N: usize> NorFlash for RamNor<N> {
        const WRITE_SIZE: usize = 4;
        const ERASE_SIZE: usize = 4096;
        fn erase(&mut self, from: u32, to: u32) -> Result<(), RamNorError> {
            let len = to.saturating_sub(from) as usize;
            let o = self.range(from, len, Self::ERASE_SIZE)?;
            self.mem[o..o + len].fill(0xFF);
            Ok(())
        }
        fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), RamNorError> {
            let o = self.range(offset, bytes.len(), Self::WRITE_SIZE)?;
            for (m, b) in self.mem[o..o + bytes.len()].iter_mut().zip(bytes) {
                *m &= *b;
            }
            Ok(())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ram_nor::RamNor;
    use super::*;
    use mochi_blimp::store::{BootSource, STORE_SIZE, Store};
    use std::prelude::rust_2024::*;

    const DEV: usize = 64 * 1024;

    #[test]
    fn region_rejects_misaligned_or_oversized_layouts() {
        assert_eq!(
            NorRegion::new(RamNor::<DEV>::new(), 100, 8192).err(),
            Some(RegionError::Unaligned)
        );
        assert_eq!(
            NorRegion::new(RamNor::<DEV>::new(), 60 * 1024, 8192).err(),
            Some(RegionError::OutOfDevice)
        );
        assert!(NorRegion::new(RamNor::<DEV>::new(), 56 * 1024, 8192).is_ok());
    }

    #[test]
    fn offsets_are_relative_to_the_region_and_bounded_by_it() {
        let mut r = NorRegion::new(RamNor::<DEV>::new(), 16 * 1024, 8192).unwrap();
        r.erase(4096).unwrap();
        r.write(4096, &[1, 2, 3, 4]).unwrap();
        assert_eq!(r.write(8192, &[0; 4]), Err(FlashError::OutOfBounds));
        assert_eq!(r.erase(8192), Err(FlashError::OutOfBounds));
        assert_eq!(r.erase(100), Err(FlashError::Unaligned));
        assert_eq!(r.write(4097, &[0; 4]), Err(FlashError::Unaligned));
        let dev = r.release();
        assert_eq!(&dev.mem[20 * 1024..20 * 1024 + 4], &[1, 2, 3, 4]);
        assert!(
            dev.mem[..16 * 1024].iter().all(|&b| b == 0xFF),
            "outside untouched"
        );
    }

    #[test]
    fn unaligned_reads_return_the_right_bytes() {
        let mut r = NorRegion::new(RamNor::<DEV>::new(), 0, 8192).unwrap();
        let data: Vec<u8> = (0..200u8).collect();
        r.write(0, &data).unwrap();
        for (off, len) in [(1u32, 3usize), (3, 70), (5, 130), (0, 200), (197, 3)] {
            let mut b = vec![0u8; len];
            r.read(off, &mut b).unwrap();
            assert_eq!(
                b,
                &data[off as usize..off as usize + len],
                "off {off} len {len}"
            );
        }
        let mut b = [0u8; 8];
        assert_eq!(r.read(8190, &mut b), Err(FlashError::OutOfBounds));
    }

    #[test]
    fn parameter_store_survives_reboot_on_the_adapter() {
        let region = NorRegion::new(RamNor::<DEV>::new(), 32 * 1024, STORE_SIZE as u32).unwrap();
        let mut flash = region;
        let (mut store, report) = Store::boot(&mut flash);
        assert_eq!(report.epoch, 1);
        assert!(report.epoch_saved.is_ok());
        let params = report.params.clone();
        store.commit(&mut flash, &params).unwrap();
        let (_, again) = Store::boot(&mut flash);
        assert_eq!(again.epoch, 2, "epoch persisted through the adapter");
        assert!(matches!(again.source, BootSource::Slot { .. }));
        assert!(flash.erases() >= 2);
    }

    #[test]
    fn device_errors_surface_as_flash_errors() {
        let mut dev = RamNor::<DEV>::new();
        dev.fail = true;
        let mut r = NorRegion::new(dev, 0, 8192).unwrap();
        assert_eq!(r.erase(0), Err(FlashError::Device));
        let mut b = [0u8; 4];
        assert_eq!(r.read(0, &mut b), Err(FlashError::Device));
    }
}
