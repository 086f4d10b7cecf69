//! The C enums' conversions and names, each derived from one table.
//!
//! Each `#[repr(C)]` enum is written out once where it belongs (cbindgen
//! reads the enum itself for the header and does not expand macros), and one
//! [`c_enum!`] table beside it lists every variant with its name string and,
//! for enums that mirror one of the core's, the core variant it stands for.
//! The macro derives the rest: `ALL`, the `u32` value to variant conversion
//! (the C side passes values as `uint32_t`), the name, and both conversions
//! to and from the core enum. Every generated `match` is exhaustive, so a
//! variant left out of a table, or one the table names that the enum lacks,
//! fails to compile: the tables cannot drift from the enums.

/// Derives `ALL`, `from_value`, `parse`, `name` and `c_name` for a C enum
/// from one table of `Variant => "name"`; with `<=> CoreEnum` the variants
/// are those of the core enum too (same names), and `From` both ways is
/// derived as well.
macro_rules! c_enum {
    ($c:ident { $($v:ident => $name:literal),+ $(,)? }) => {
        impl $c {
            /// Every variant, in declaration order.
            #[allow(dead_code)]
            pub const ALL: &'static [$c] = &[$($c::$v),+];

            /// The variant whose C value is `value`, if any.
            pub fn from_value(value: u32) -> Option<$c> {
                Self::ALL.iter().copied().find(|v| *v as u32 == value)
            }

            /// The value as a variant, or INVALID_ARGUMENT naming `what`
            /// ("mode 7 is not a citra_control_mode").
            #[allow(dead_code)]
            pub fn parse(value: u32, what: &str) -> $crate::capi::ffi::CResult<$c> {
                Self::from_value(value).ok_or_else(|| {
                    $crate::capi::status::CError::new(
                        $crate::capi::status::citra_status::InvalidArgument,
                        format!("{what} {value} is not a {}", stringify!($c)),
                    )
                })
            }

            /// The variant's human-readable name.
            #[allow(dead_code)]
            pub fn name(self) -> &'static str {
                match self {
                    $($c::$v => $name),+
                }
            }

            /// The name as a static NUL-terminated C string.
            #[allow(dead_code)]
            pub fn c_name(self) -> *const std::ffi::c_char {
                let s: &'static str = match self {
                    $($c::$v => concat!($name, "\0")),+
                };
                s.as_ptr() as *const std::ffi::c_char
            }
        }
    };
    ($c:ident <=> $core:ident { $($v:ident => $name:literal),+ $(,)? }) => {
        c_enum!($c { $($v => $name),+ });

        impl From<$core> for $c {
            fn from(v: $core) -> $c {
                match v {
                    $($core::$v => $c::$v),+
                }
            }
        }

        impl From<$c> for $core {
            fn from(v: $c) -> $core {
                match v {
                    $($c::$v => $core::$v),+
                }
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;
    use std::ffi::CStr;

    use super::super::agents::citra_control_mode;
    use super::super::lights::citra_light_state;
    use super::super::map::citra_boundary_kind;
    use super::super::status::{citra_status, citra_status_str};
    use crate::map::{BoundaryKind, LightState};
    use crate::scene::ControlMode;

    /// Every status has its own name, the one citra_status_str returns; the
    /// values are 0..N with no gap, and each converts back from its value.
    #[test]
    fn every_status_has_a_string() {
        let mut seen = HashSet::new();
        for (k, s) in citra_status::ALL.iter().enumerate() {
            assert_eq!(*s as u32, k as u32, "status values are 0..N in order");
            assert_eq!(citra_status::from_value(k as u32), Some(*s));
            let c = unsafe { CStr::from_ptr(citra_status_str(*s as u32)) }.to_str().unwrap();
            assert_eq!(c, s.name());
            assert!(!c.is_empty() && c != "unknown status", "{s:?}");
            assert!(seen.insert(c), "two statuses named '{c}'");
        }
        assert_eq!(citra_status::ALL.len(), citra_status::Panic as usize + 1);
        let n = citra_status::ALL.len() as u32;
        for v in [n, n + 1, 999, u32::MAX] {
            assert_eq!(citra_status::from_value(v), None);
            assert_eq!(unsafe { CStr::from_ptr(citra_status_str(v)) }.to_str().unwrap(), "unknown status");
        }
    }

    #[test]
    fn mirrored_enums_convert_both_ways() {
        for m in citra_control_mode::ALL {
            assert_eq!(citra_control_mode::from(ControlMode::from(*m)), *m);
            assert_eq!(citra_control_mode::parse(*m as u32, "mode").unwrap(), *m);
        }
        for l in citra_light_state::ALL {
            assert_eq!(citra_light_state::from(LightState::from(*l)), *l);
        }
        for b in citra_boundary_kind::ALL {
            assert_eq!(citra_boundary_kind::from(BoundaryKind::from(*b)), *b);
        }
        assert_eq!(LightState::from(citra_light_state::Red), LightState::Red);
        assert_eq!(ControlMode::from(citra_control_mode::Host), ControlMode::Host);
        let e = citra_light_state::parse(4, "state").unwrap_err();
        assert_eq!(e.status, citra_status::InvalidArgument);
        assert_eq!(e.message, "state 4 is not a citra_light_state");
        assert!(citra_control_mode::parse(3, "mode").is_err());
        assert!(citra_boundary_kind::from_value(4).is_none());
    }
}
