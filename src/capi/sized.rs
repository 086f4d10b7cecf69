//! Plumbing for structs that may grow and for caller arrays: structs whose
//! first field is a `size_t size` the caller sets (so that a host compiled
//! against an older, shorter layout keeps working), and copies into caller
//! arrays that report the length needed.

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
