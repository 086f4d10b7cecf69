//! Plumbing for structs that may grow and for caller arrays: structs whose
//! first field is a `size_t size` the caller sets (so that a host compiled
//! against an older, shorter layout keeps working), arrays of such structs
//! whose element size the caller passes, and copies into caller arrays that
//! report the length needed.
//!
//! The rule for every sized struct: the library reads or writes only the
//! first min(size, sizeof) bytes the caller declared, and gives the fields
//! past them their defaults (inputs) or leaves them alone (outputs); a size
//! below the struct's first published layout (`min_size`) is refused.

use super::ffi::{non_null, slice_mut, CResult};
use super::status::{citra_status, CError};

/// The `size` a caller set in a sized struct, checked against the first
/// published layout (`min_size`).
fn caller_size<T>(p: *const T, min_size: usize, what: &str) -> CResult<usize> {
    non_null(p, what)?;
    // SAFETY: non-NULL, and per the API contract a readable struct whose first field is a usize.
    let size = unsafe { (p as *const usize).read() };
    if size < min_size {
        return Err(CError::new(
            citra_status::InvalidArgument,
            format!("{what}->size is {size}; set it to sizeof the struct ({} bytes in this version)", std::mem::size_of::<T>()),
        ));
    }
    Ok(size)
}

/// Checks the `size` a caller set in a sized out-param before the call does
/// anything (reads nothing else of the struct).
pub fn check_size<T>(p: *const T, min_size: usize, what: &str) -> CResult<()> {
    caller_size(p, min_size, what).map(|_| ())
}

/// Writes `value` into a sized struct: its first `size` bytes (at most the
/// whole struct), with `size` set to the bytes written.
pub fn write_sized<T: Copy>(out: *mut T, mut value: T, min_size: usize, what: &str) -> CResult<()> {
    let n = caller_size(out, min_size, what)?.min(std::mem::size_of::<T>());
    // SAFETY: T starts with a usize (the callers' layouts).
    unsafe { (&mut value as *mut T as *mut usize).write(n) };
    // SAFETY: both hold at least n bytes; they do not overlap.
    unsafe { std::ptr::copy_nonoverlapping(&value as *const T as *const u8, out as *mut u8, n) };
    Ok(())
}

/// The size of a struct's first published layout: the offset of the first
/// field added later (`sized_prefix!(citra_agent_report, collision_events)`).
macro_rules! sized_prefix {
    ($t:ty, $first_new_field:ident) => {
        std::mem::offset_of!($t, $first_new_field)
    };
}
pub(crate) use sized_prefix;

/// Reads an optional sized struct: NULL gives `defaults`.
pub fn read_sized_or<T: Copy>(p: *const T, defaults: T, min_size: usize, what: &str) -> CResult<T> {
    if p.is_null() {
        Ok(defaults)
    } else {
        read_sized(p, defaults, min_size, what)
    }
}

/// Writes `items` into a caller array of sized structs whose elements are
/// `elem_size` bytes apart (the caller's sizeof; at least `min_size`):
/// the first min(elem_size, sizeof T) bytes of each, with its `size` set to
/// that. `*out_len` (may be NULL) gets the number of items, also when the
/// array holds fewer than that (CITRA_STATUS_BUFFER_TOO_SMALL, array
/// unchanged). A NULL `buf` is fine with capacity 0 (a count query).
pub fn write_sized_items<T: Copy>(items: &[T], buf: *mut T, elem_size: usize, min_size: usize, capacity: usize, out_len: *mut usize, what: &str) -> CResult<()> {
    if elem_size < min_size {
        return Err(CError::new(
            citra_status::InvalidArgument,
            format!("{what}: element size {elem_size}; pass sizeof the struct ({} bytes in this version)", std::mem::size_of::<T>()),
        ));
    }
    if !out_len.is_null() {
        // SAFETY: non-NULL out-param.
        unsafe { *out_len = items.len() };
    }
    if capacity < items.len() {
        return Err(CError::new(citra_status::BufferTooSmall, format!("{what}: room for {capacity}, {} needed", items.len())));
    }
    if capacity == 0 {
        return Ok(());
    }
    non_null(buf, what)?;
    if capacity.checked_mul(elem_size).is_none_or(|b| b > isize::MAX as usize) {
        return Err(CError::new(citra_status::InvalidArgument, format!("{what}: capacity {capacity} x {elem_size} bytes is too large")));
    }
    let n = elem_size.min(std::mem::size_of::<T>());
    for (k, item) in items.iter().enumerate() {
        let mut value = *item;
        // SAFETY: T starts with a usize (the callers' layouts).
        unsafe { (&mut value as *mut T as *mut usize).write(n) };
        // SAFETY: the caller's array holds `capacity` elements of elem_size
        // bytes, k < items.len() <= capacity, and n <= elem_size.
        unsafe { std::ptr::copy_nonoverlapping(&value as *const T as *const u8, (buf as *mut u8).add(k * elem_size), n) };
    }
    Ok(())
}

/// Reads a sized struct: the caller's first `size` bytes over `defaults`,
/// so that fields an older host does not know keep their defaults.
pub fn read_sized<T: Copy>(p: *const T, mut defaults: T, min_size: usize, what: &str) -> CResult<T> {
    let n = caller_size(p, min_size, what)?.min(std::mem::size_of::<T>());
    // SAFETY: the caller's struct holds at least n readable bytes; `defaults` is a T.
    unsafe { std::ptr::copy_nonoverlapping(p as *const u8, &mut defaults as *mut T as *mut u8, n) };
    Ok(defaults)
}

/// Copies `items` into a caller array of `capacity` elements. `*out_len`
/// (may be NULL) gets the number of items, also when the array is too
/// small (CITRA_STATUS_BUFFER_TOO_SMALL, array unchanged).
pub fn copy_items<T: Copy>(items: &[T], buf: *mut T, capacity: usize, out_len: *mut usize) -> CResult<()> {
    if !out_len.is_null() {
        // SAFETY: non-NULL out-param.
        unsafe { *out_len = items.len() };
    }
    if capacity < items.len() {
        return Err(CError::new(citra_status::BufferTooSmall, format!("room for {capacity}, {} needed", items.len())));
    }
    slice_mut(buf, capacity, "buf")?[..items.len()].copy_from_slice(items);
    Ok(())
}
