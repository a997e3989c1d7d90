//! FNV-1a digests of commanded lengths, so that runs on different machines (host, Cortex-M4F
//! in QEMU) can be compared bit for bit.
//!
//! The digest of a sequence of commands is the 64-bit FNV-1a hash of, for every command in
//! order and for every bar `L1..L6`, the four little-endian bytes of `f32::to_bits` of the
//! target length. Equal digests mean (up to hash collisions) identical bit patterns.

use sixbar_hal::BankCommand;

/// 64-bit FNV-1a (Fowler-Noll-Vo), byte-wise.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Fnv1a(u64);

impl Fnv1a {
    /// FNV-1a 64-bit offset basis.
    pub const OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
    /// FNV-1a 64-bit prime.
    pub const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// The empty hash.
    pub const fn new() -> Self {
        Self(Self::OFFSET_BASIS)
    }

    /// Feeds bytes.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(Self::PRIME);
        }
    }

    /// Feeds the bit pattern of an `f32`, little-endian.
    pub fn write_f32(&mut self, v: f32) {
        self.write(&v.to_bits().to_le_bytes());
    }

    /// Feeds the six target lengths of a command.
    pub fn write_command(&mut self, c: &BankCommand) {
        for &l in &c.target_length_m {
            self.write_f32(l);
        }
    }

    /// The hash so far.
    pub const fn finish(&self) -> u64 {
        self.0
    }
}

impl Default for Fnv1a {
    fn default() -> Self {
        Self::new()
    }
}

/// A running digest of commands and their count.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct CommandDigest {
    hash: Fnv1a,
    count: u64,
}

impl CommandDigest {
    /// No command yet.
    pub const fn new() -> Self {
        Self {
            hash: Fnv1a::new(),
            count: 0,
        }
    }

    /// Adds one command.
    pub fn push(&mut self, c: &BankCommand) {
        self.hash.write_command(c);
        self.count = self.count.wrapping_add(1);
    }

    /// The digest so far.
    pub const fn digest(&self) -> u64 {
        self.hash.finish()
    }

    /// Commands added so far.
    pub const fn count(&self) -> u64 {
        self.count
    }
}

/// The FNV-1a digest of a sequence of commands (see the module docs).
pub fn digest_commands<'a, I: IntoIterator<Item = &'a BankCommand>>(commands: I) -> u64 {
    let mut d = CommandDigest::new();
    for c in commands {
        d.push(c);
    }
    d.digest()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_reference_vectors() {
        // Published FNV-1a 64 test vectors.
        let h = |s: &str| {
            let mut f = Fnv1a::new();
            f.write(s.as_bytes());
            f.finish()
        };
        assert_eq!(h(""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(h("a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(h("foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn digest_is_over_le_bit_patterns_in_order() {
        let a = BankCommand {
            target_length_m: [0.18, 0.2, 0.22, 0.24, 0.26, 0.18],
        };
        let b = BankCommand {
            target_length_m: [0.26; 6],
        };
        let mut f = Fnv1a::new();
        for c in [&a, &b] {
            for l in c.target_length_m {
                f.write(&l.to_bits().to_le_bytes());
            }
        }
        assert_eq!(digest_commands([&a, &b]), f.finish());
        assert_ne!(digest_commands([&a, &b]), digest_commands([&b, &a]));
        // one ulp changes the digest
        let mut c = a;
        c.target_length_m[3] = f32::from_bits(c.target_length_m[3].to_bits() + 1);
        assert_ne!(digest_commands([&a]), digest_commands([&c]));
        let mut d = CommandDigest::new();
        d.push(&a);
        d.push(&b);
        assert_eq!((d.digest(), d.count()), (digest_commands([&a, &b]), 2));
        assert_eq!(digest_commands(core::iter::empty()), Fnv1a::OFFSET_BASIS);
    }
}
