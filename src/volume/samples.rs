//! Where a volume's samples live: in memory, or mapped from the file they were read from
//! (`memmap2`, a private copy-on-write mapping). A mapped volume opens without reading its
//! samples into memory: the pages a computation touches are read from the file, and the
//! system may drop them again under memory pressure, so a time series larger than memory can be
//! opened, played and measured. Writes (a byte-order fix, an edit) change the private copy,
//! never the file. Either way the samples read as one slice.

use std::marker::PhantomData;
use std::ops::{Deref, DerefMut};

/// A volume's samples of type `T`, x fastest, all timesteps: owned or mapped.
pub struct Samples<T> {
    repr: Repr<T>,
}

enum Repr<T> {
    Owned(Vec<T>),
    Mapped {
        map: memmap2::MmapMut,
        len: usize,
        /// Whether anything was written through the mapping (its private copy of those pages
        /// then differs from the file, and must never be dropped).
        written: bool,
        _t: PhantomData<T>,
    },
}

impl<T: bytemuck::Pod> Samples<T> {
    /// `len` samples of `file` from byte `offset` on, mapped copy-on-write; `None` where the
    /// mapping fails or would not be aligned for `T` (the caller then reads them).
    pub fn map(file: &std::fs::File, offset: u64, len: usize) -> Option<Samples<T>> {
        let size = std::mem::size_of::<T>();
        let bytes = len.checked_mul(size)?;
        if offset % size as u64 != 0 || bytes == 0 {
            return None;
        }
        // SAFETY: the mapping is private (copy-on-write): writes never reach the file. Another
        // program truncating the file while it is open would fault on access, as with any
        // mapped file; the readers check its length first.
        let map = unsafe {
            memmap2::MmapOptions::new()
                .offset(offset)
                .len(bytes)
                .map_copy(file)
                .ok()?
        };
        // memmap2 aligns the mapping to a page and points `map` at `offset` within it.
        if map.as_ptr() as usize % std::mem::align_of::<T>() != 0 {
            return None;
        }
        #[cfg(unix)]
        {
            // Read ahead in the order most passes read (x fastest, slab after slab).
            let _ = map.advise(memmap2::Advice::Sequential);
        }
        Some(Samples {
            repr: Repr::Mapped {
                map,
                len,
                written: false,
                _t: PhantomData,
            },
        })
    }

    /// Whether the samples are mapped from their file.
    pub fn is_mapped(&self) -> bool {
        matches!(self.repr, Repr::Mapped { .. })
    }

    /// Asks the system to start reading samples `range` of a mapped set from the file in the
    /// background (`madvise(MADV_WILLNEED)`), so that a pass over them soon after finds them in
    /// memory; nothing for samples in memory or a range past the end. Returns whether it asked.
    pub fn will_need(&self, range: std::ops::Range<usize>) -> bool {
        match &self.repr {
            Repr::Owned(_) => false,
            Repr::Mapped { map, len, .. } => {
                let (start, end) = (range.start.min(*len), range.end.min(*len));
                if start >= end {
                    return false;
                }
                let size = std::mem::size_of::<T>();
                #[cfg(unix)]
                {
                    map.advise_range(memmap2::Advice::WillNeed, start * size, (end - start) * size)
                        .is_ok()
                }
                #[cfg(not(unix))]
                {
                    let _ = (map, size);
                    false
                }
            }
        }
    }

    /// Lets the system take the pages of samples `range` out of this process's memory once a
    /// pass has read them (`madvise(MADV_DONTNEED)`): they stay in the page cache while the
    /// system has room, and are read again from there or from the file when next touched, the
    /// same samples. So a pass over a mapped volume larger than memory holds only what it is
    /// reading. Nothing for samples in memory, nor once anything was written through the
    /// mapping (those pages exist only in this process).
    pub fn release(&self, range: std::ops::Range<usize>) {
        if let Repr::Mapped {
            map,
            len,
            written: false,
            ..
        } = &self.repr
        {
            let (start, end) = (range.start.min(*len), range.end.min(*len));
            if start >= end {
                return;
            }
            let size = std::mem::size_of::<T>();
            #[cfg(unix)]
            // SAFETY: nothing was written through the mapping, so every page of it is the
            // file's: dropping one changes no sample (the next read maps the file's page again).
            unsafe {
                let _ =
                    map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, start * size, (end - start) * size);
            }
            #[cfg(not(unix))]
            let _ = (map, size);
        }
    }

    /// The samples in memory (a copy of mapped ones).
    pub fn into_vec(self) -> Vec<T> {
        match self.repr {
            Repr::Owned(v) => v,
            Repr::Mapped { .. } => self.to_vec(),
        }
    }

    pub fn as_slice(&self) -> &[T] {
        self
    }

    pub fn as_mut_slice(&mut self) -> &mut [T] {
        self
    }
}

impl<T: bytemuck::Pod> Deref for Samples<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        match &self.repr {
            Repr::Owned(v) => v,
            Repr::Mapped { map, len, .. } => &bytemuck::cast_slice(&map[..])[..*len],
        }
    }
}

impl<T: bytemuck::Pod> DerefMut for Samples<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        match &mut self.repr {
            Repr::Owned(v) => v,
            Repr::Mapped { map, len, written, .. } => {
                *written = true;
                &mut bytemuck::cast_slice_mut(&mut map[..])[..*len]
            }
        }
    }
}

impl<T> From<Vec<T>> for Samples<T> {
    fn from(v: Vec<T>) -> Self {
        Samples { repr: Repr::Owned(v) }
    }
}

impl<T> FromIterator<T> for Samples<T> {
    fn from_iter<I: IntoIterator<Item = T>>(i: I) -> Self {
        Samples {
            repr: Repr::Owned(i.into_iter().collect()),
        }
    }
}

impl<T: bytemuck::Pod> Samples<T> {
    /// The samples in memory, to grow them (a mapped set is copied once).
    fn owned(&mut self) -> &mut Vec<T> {
        if let Repr::Mapped { .. } = self.repr {
            self.repr = Repr::Owned(self.to_vec());
        }
        match &mut self.repr {
            Repr::Owned(v) => v,
            Repr::Mapped { .. } => unreachable!("copied above"),
        }
    }
}

impl<T: bytemuck::Pod> Extend<T> for Samples<T> {
    fn extend<I: IntoIterator<Item = T>>(&mut self, i: I) {
        self.owned().extend(i)
    }
}

impl<T: bytemuck::Pod> IntoIterator for Samples<T> {
    type Item = T;
    type IntoIter = std::vec::IntoIter<T>;
    fn into_iter(self) -> Self::IntoIter {
        self.into_vec().into_iter()
    }
}

impl<T: bytemuck::Pod> Clone for Samples<T> {
    /// A copy in memory: a mapped volume's copy holds its samples as they are now (edits
    /// included), not the file's.
    fn clone(&self) -> Self {
        self.to_vec().into()
    }
}

impl<T: bytemuck::Pod + std::fmt::Debug> std::fmt::Debug for Samples<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = if self.is_mapped() { "mapped" } else { "owned" };
        write!(f, "Samples({kind}, {} samples)", self.len())
    }
}

impl<T: bytemuck::Pod + PartialEq> PartialEq for Samples<T> {
    fn eq(&self, o: &Self) -> bool {
        self[..] == o[..]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapped_samples_read_as_the_file_and_writes_stay_private() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.raw");
        let v: Vec<u16> = (0..1000u16).map(|i| i.wrapping_mul(37)).collect();
        let mut bytes = vec![0u8; 6];
        bytes.extend(v.iter().flat_map(|x| x.to_ne_bytes()));
        std::fs::write(&p, &bytes).unwrap();
        let f = std::fs::File::open(&p).unwrap();
        // At an odd offset a u16 slice would be misaligned: refused, for the caller to read.
        assert!(Samples::<u16>::map(&f, 5, 10).is_none());
        let mut m = Samples::<u16>::map(&f, 6, 1000).unwrap();
        assert!(m.is_mapped());
        assert_eq!(&m[..], &v[..]);
        m[3] = 7;
        assert_eq!(m[3], 7);
        assert_eq!(std::fs::read(&p).unwrap(), bytes, "the file is untouched");
        let c = m.clone();
        assert!(!c.is_mapped() && c[3] == 7);
    }
}
