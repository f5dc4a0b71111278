//! Layout fingerprints of the wire samples, computed at compile time and put into each
//! sample's iceoryx2 type name.
//!
//! iceoryx2 refuses to connect two processes whose payload types differ in type name,
//! size or alignment. A same-size change — two fields swapped, a `u64` retyped as `f64`,
//! a field renamed — would pass that check and be misread silently. [`wire_type!`]
//! therefore implements `ZeroCopySend` with a type name of the form
//! `"<name>/v<N>#<16 hex digits>"`, the digits being an FNV-1a hash of the struct's name,
//! size and alignment and, for each field in declaration order, its name, its type as
//! written, its offset and its size. Any such change changes the name, and iceoryx2
//! refuses the connection (`IncompatibleTypes`), which [`crate::ipc`] reports naming
//! the sample.
//!
//! The macro's field list cannot drift from the struct: it destructures the struct
//! exhaustively (a field added to the struct but not to the list fails to compile),
//! binds each field to the listed type (a retype fails to compile), and asserts at
//! compile time that the offsets increase in list order (a reorder of the struct alone
//! fails to compile). Offsets and sizes come from the compiler (`offset_of!`,
//! `size_of`), never from the list.

#[doc(hidden)]
pub use iceoryx2::prelude::ZeroCopySend as __ZeroCopySend;

/// FNV-1a (64-bit) state, usable in `const` context.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fnv(pub u64);

impl Fnv {
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// The offset basis.
    pub const fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    /// Hashes `bytes` then a 0 separator (so `"ab","c"` and `"a","bc"` differ).
    pub const fn bytes(self, bytes: &[u8]) -> Self {
        let mut h = self.0;
        let mut i = 0;
        while i < bytes.len() {
            h ^= bytes[i] as u64;
            h = h.wrapping_mul(Self::PRIME);
            i += 1;
        }
        h = h.wrapping_mul(Self::PRIME); // the separator (xor 0)
        Fnv(h)
    }

    /// Hashes a string.
    pub const fn str(self, s: &str) -> Self {
        self.bytes(s.as_bytes())
    }

    /// Hashes a number (little-endian bytes).
    pub const fn num(self, n: u64) -> Self {
        self.bytes(&n.to_le_bytes())
    }
}

impl Default for Fnv {
    fn default() -> Self {
        Self::new()
    }
}

/// Length of the `#` and the 16 hex digits appended to the base name.
pub const SUFFIX_LEN: usize = 17;

/// `base` followed by `#` and `hash` as 16 lower-case hex digits, as bytes (ASCII if
/// `base` is). `N` must be `base.len() + SUFFIX_LEN`; a wrong `N` fails const evaluation.
pub const fn type_name_bytes<const N: usize>(base: &str, hash: u64) -> [u8; N] {
    assert!(N == base.len() + SUFFIX_LEN, "N must be base.len() + 17");
    let b = base.as_bytes();
    let mut out = [0u8; N];
    let mut i = 0;
    while i < b.len() {
        out[i] = b[i];
        i += 1;
    }
    out[i] = b'#';
    let mut d = 0;
    while d < 16 {
        let nibble = ((hash >> (60 - 4 * d)) & 0xf) as u8;
        out[i + 1 + d] = if nibble < 10 {
            b'0' + nibble
        } else {
            b'a' + nibble - 10
        };
        d += 1;
    }
    out
}

/// Converts the ASCII bytes of [`type_name_bytes`] to `&str` in const context.
pub const fn as_str(bytes: &'static [u8]) -> &'static str {
    match core::str::from_utf8(bytes) {
        Ok(s) => s,
        Err(_) => panic!("a type name must be UTF-8"),
    }
}

/// Implements `ZeroCopySend` for a `#[repr(C)]` sample struct with a type name that
/// carries its layout fingerprint, and defines `LAYOUT_FINGERPRINT` and `TYPE_NAME` on it.
///
/// ```ignore
/// wire_type!(StateSample, "dp::StateSample/v1", { seq: u64, t_sim: f64, ... });
/// ```
///
/// List every field in declaration order with its type as written in the struct (the
/// macro fails to compile otherwise). The struct must be `#[repr(C)]` and must not
/// derive `ZeroCopySend` itself.
#[macro_export]
macro_rules! wire_type {
    ($ty:ident, $base:literal, { $($field:ident : $fty:ty),+ $(,)? }) => {
        const _: () = {
            // The list is exhaustive and its types are the struct's.
            #[allow(dead_code, clippy::too_many_arguments)]
            fn fields_are_the_structs(s: $ty) {
                fn zero_copy_send<T: $crate::fingerprint::__ZeroCopySend>(_: &T) {}
                let $ty { $($field),+ } = s;
                $( let $field: $fty = $field; zero_copy_send(&$field); )+
            }
            // The list is in declaration order (repr(C) offsets increase along it).
            let offsets = [$(core::mem::offset_of!($ty, $field)),+];
            let mut i = 1;
            while i < offsets.len() {
                assert!(offsets[i] > offsets[i - 1], "list the fields in declaration order");
                i += 1;
            }
        };

        impl $ty {
            /// Hash of this sample's name, size, alignment and fields (name, type,
            /// offset, size), computed at compile time (see `shared::fingerprint`).
            pub const LAYOUT_FINGERPRINT: u64 = {
                let h = $crate::fingerprint::Fnv::new()
                    .str(stringify!($ty))
                    .num(core::mem::size_of::<$ty>() as u64)
                    .num(core::mem::align_of::<$ty>() as u64);
                $(
                    let h = h
                        .str(stringify!($field))
                        .str(stringify!($fty))
                        .num(core::mem::offset_of!($ty, $field) as u64)
                        .num(core::mem::size_of::<$fty>() as u64);
                )+
                h.0
            };

            /// The iceoryx2 type name: the base name, `#`, the fingerprint in hex.
            pub const TYPE_NAME: &'static str = {
                const BYTES: [u8; $base.len() + $crate::fingerprint::SUFFIX_LEN] =
                    $crate::fingerprint::type_name_bytes($base, $ty::LAYOUT_FINGERPRINT);
                $crate::fingerprint::as_str(&BYTES)
            };
        }

        // SAFETY: the struct is `#[repr(C)]` (required of every caller), every field is
        // `ZeroCopySend` (checked above), and the type name changes with the layout.
        unsafe impl $crate::fingerprint::__ZeroCopySend for $ty {
            unsafe fn type_name() -> &'static str {
                $ty::TYPE_NAME
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a hex formatter that drops or misorders digits.
    #[test]
    fn the_suffix_is_the_hash_in_hex() {
        const B: [u8; 3 + SUFFIX_LEN] = type_name_bytes("a/b", 0x0123_4567_89ab_cdef);
        assert_eq!(as_str(&B), "a/b#0123456789abcdef");
    }

    /// Catches a hash that ignores the separator (shifting a byte between two fields
    /// would not change it) or that is not FNV-1a.
    #[test]
    fn the_hash_separates_its_parts() {
        let ab_c = Fnv::new().str("ab").str("c");
        let a_bc = Fnv::new().str("a").str("bc");
        assert_ne!(ab_c, a_bc);
        // FNV-1a of "a" is 0xaf63dc4c8601ec8c; ours adds the separator multiply.
        assert_eq!(
            Fnv::new().str("a").0,
            0xaf63_dc4c_8601_ec8c_u64.wrapping_mul(Fnv::PRIME)
        );
    }

    mod one {
        #[derive(Debug, Clone, Copy)]
        #[repr(C)]
        pub struct Probe {
            pub a: u64,
            pub b: f64,
        }
        crate::wire_type!(Probe, "t::Probe/v1", { a: u64, b: f64 });
    }
    mod swapped {
        #[derive(Debug, Clone, Copy)]
        #[repr(C)]
        pub struct Probe {
            pub b: f64,
            pub a: u64,
        }
        crate::wire_type!(Probe, "t::Probe/v1", { b: f64, a: u64 });
    }
    mod retyped {
        #[derive(Debug, Clone, Copy)]
        #[repr(C)]
        pub struct Probe {
            pub a: u64,
            pub b: u64,
        }
        crate::wire_type!(Probe, "t::Probe/v1", { a: u64, b: u64 });
    }
    mod renamed {
        #[derive(Debug, Clone, Copy)]
        #[repr(C)]
        pub struct Probe {
            pub a: u64,
            pub c: f64,
        }
        crate::wire_type!(Probe, "t::Probe/v1", { a: u64, c: f64 });
    }

    /// Same size, same alignment, same base name: a reorder, a retype and a rename each
    /// give a different type name. Catches a fingerprint that hashes only the size or
    /// only the names.
    #[test]
    fn same_size_changes_change_the_type_name() {
        use core::mem::size_of;
        assert_eq!(size_of::<one::Probe>(), size_of::<swapped::Probe>());
        assert_eq!(size_of::<one::Probe>(), size_of::<retyped::Probe>());
        let names = [
            one::Probe::TYPE_NAME,
            swapped::Probe::TYPE_NAME,
            retyped::Probe::TYPE_NAME,
            renamed::Probe::TYPE_NAME,
        ];
        for (i, a) in names.iter().enumerate() {
            assert!(a.starts_with("t::Probe/v1#"), "{a}");
            assert_eq!(a.len(), "t::Probe/v1".len() + SUFFIX_LEN);
            for b in &names[i + 1..] {
                assert_ne!(a, b);
            }
        }
        // SAFETY: type_name only returns the const string.
        assert_eq!(
            unsafe { <one::Probe as __ZeroCopySend>::type_name() },
            one::Probe::TYPE_NAME
        );
    }
}
