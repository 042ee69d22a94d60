//! The C ABI, declared in `include/aerodash_policy.h` (kept in step by a test that compares every
//! `extern "C"` name here with the header), version [`ABI_VERSION`] (`AERODASH_POLICY_ABI_VERSION`):
//! `aerodash_policy_act` takes the 27-value world-frame observation and the goal heading and turns
//! the observation into the goal frame itself. Version 1 took the goal-frame observation alone,
//! version 2 the 23-value world-frame observation without the next waypoint.
//!
//! Ownership: `aerodash_policy_new` returns a heap handle the caller releases with
//! `aerodash_policy_free`. A handle is not thread-safe (it owns its work buffers); use one per
//! thread. Errors: functions return NULL / a non-zero code and store a message that
//! `aerodash_policy_last_error` copies out. The slot is process-wide (no thread-locals without
//! `std`): it holds the most recent failure of any thread, and success does not clear it.

use crate::{Policy, ACT_DIM, OBS_DIM};
use core::cell::UnsafeCell;
use core::ffi::c_char;
use core::fmt::Write;
use core::sync::atomic::{AtomicBool, Ordering};

/// Version of the C ABI (`AERODASH_POLICY_ABI_VERSION` in the header): 3 =
/// `aerodash_policy_act(policy, obs_world, goal_yaw_rad, action, action_normalised)` with
/// `obs_world[27]` ([`OBS_DIM`]) on deployment files of format [`crate::FORMAT`].
pub const ABI_VERSION: u32 = 3;

/// Opaque handle of the C ABI (a boxed [`Policy`]).
pub struct AerodashPolicy {
    policy: Policy,
}

/// Longest message kept, bytes (longer ones are cut at a UTF-8 boundary).
const ERROR_CAPACITY: usize = 512;

/// The last error message, behind a spin lock (held only for a short copy).
struct ErrorSlot {
    locked: AtomicBool,
    inner: UnsafeCell<(usize, [u8; ERROR_CAPACITY])>,
}

// SAFETY: `inner` is only touched between acquiring and releasing `locked`.
unsafe impl Sync for ErrorSlot {}

static LAST_ERROR: ErrorSlot =
    ErrorSlot { locked: AtomicBool::new(false), inner: UnsafeCell::new((0, [0; ERROR_CAPACITY])) };

impl ErrorSlot {
    fn with<R>(&self, f: impl FnOnce(&mut (usize, [u8; ERROR_CAPACITY])) -> R) -> R {
        while self.locked.compare_exchange_weak(false, true, Ordering::Acquire, Ordering::Relaxed).is_err() {
            core::hint::spin_loop();
        }
        // SAFETY: the lock is held, so this is the only reference.
        let r = f(unsafe { &mut *self.inner.get() });
        self.locked.store(false, Ordering::Release);
        r
    }
}

/// Writes into a fixed buffer, silently cutting at the last whole character that fits.
struct Truncating<'a> {
    buf: &'a mut [u8; ERROR_CAPACITY],
    len: usize,
}

impl Write for Truncating<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        for ch in s.chars() {
            let mut tmp = [0u8; 4];
            let b = ch.encode_utf8(&mut tmp).as_bytes();
            if self.len + b.len() > ERROR_CAPACITY {
                break;
            }
            self.buf[self.len..self.len + b.len()].copy_from_slice(b);
            self.len += b.len();
        }
        Ok(())
    }
}

fn set_error(msg: core::fmt::Arguments<'_>) {
    LAST_ERROR.with(|(len, buf)| {
        let mut w = Truncating { buf, len: 0 };
        let _ = w.write_fmt(msg);
        *len = w.len;
    });
}

/// Loads a deployment file from `len` bytes at `bytes` (the caller keeps ownership of them).
/// Returns NULL on failure (see `aerodash_policy_last_error`), including a policy whose
/// observation/action sizes are not 27/4.
///
/// # Safety
/// `bytes` must point to `len` readable bytes (or be NULL, which is refused).
#[no_mangle]
pub unsafe extern "C" fn aerodash_policy_new(bytes: *const u8, len: usize) -> *mut AerodashPolicy {
    if bytes.is_null() {
        set_error(format_args!("aerodash_policy_new: bytes is NULL"));
        return core::ptr::null_mut();
    }
    // SAFETY: the caller guarantees `len` readable bytes.
    let data = unsafe { core::slice::from_raw_parts(bytes, len) };
    match Policy::from_bytes(data) {
        Ok(policy) if policy.obs_dim() == OBS_DIM && policy.act_dim() == ACT_DIM => {
            alloc::boxed::Box::into_raw(alloc::boxed::Box::new(AerodashPolicy { policy }))
        }
        Ok(policy) => {
            set_error(format_args!(
                "aerodash_policy_new: the policy maps {} observations to {} actions; this ABI needs {OBS_DIM} → {ACT_DIM}",
                policy.obs_dim(),
                policy.act_dim()
            ));
            core::ptr::null_mut()
        }
        Err(e) => {
            set_error(format_args!("aerodash_policy_new: {e}"));
            core::ptr::null_mut()
        }
    }
}

/// One world-frame observation (`obs_world[27]`, the layout of docs/DEPLOYMENT.md) and the goal
/// heading `goal_yaw_rad` [rad] to the command `action[4]` = (collective mass-normalised thrust
/// m/s², body rates x, y, z rad/s); the observation is turned into the goal frame inside
/// ([`crate::to_goal_frame`]). If `action_normalised` is not NULL it receives the sanitised network
/// action in [−1, 1] (the next observation's `prev_action`). Returns 0 on success, −1 on a NULL
/// argument or a goal heading that is not finite or exceeds ±1e6 rad.
///
/// # Safety
/// `policy` must come from `aerodash_policy_new` and not be freed; `obs_world` must point to 27 readable
/// floats, `action` (and `action_normalised` unless NULL) to 4 writable floats.
#[no_mangle]
pub unsafe extern "C" fn aerodash_policy_act(
    policy: *mut AerodashPolicy,
    obs_world: *const f32,
    goal_yaw_rad: f32,
    action: *mut f32,
    action_normalised: *mut f32,
) -> i32 {
    if policy.is_null() || obs_world.is_null() || action.is_null() {
        set_error(format_args!("aerodash_policy_act: policy, obs_world and action must not be NULL"));
        return -1;
    }
    // SAFETY: the caller guarantees a live handle and buffers of these lengths.
    let (p, obs_world, action) = unsafe {
        (
            &mut (*policy).policy,
            core::slice::from_raw_parts(obs_world, OBS_DIM),
            core::slice::from_raw_parts_mut(action, ACT_DIM),
        )
    };
    let mut scratch = [0.0f32; ACT_DIM];
    let norm: &mut [f32] = if action_normalised.is_null() {
        &mut scratch
    } else {
        // SAFETY: as above.
        unsafe { core::slice::from_raw_parts_mut(action_normalised, ACT_DIM) }
    };
    match p.act_full(obs_world, goal_yaw_rad, action, norm) {
        Ok(()) => 0,
        Err(e) => {
            set_error(format_args!("aerodash_policy_act: {e}"));
            -1
        }
    }
}

/// Releases a handle from `aerodash_policy_new`; NULL is ignored.
///
/// # Safety
/// `policy` must come from `aerodash_policy_new` and not have been freed already.
#[no_mangle]
pub unsafe extern "C" fn aerodash_policy_free(policy: *mut AerodashPolicy) {
    if !policy.is_null() {
        // SAFETY: the pointer came from Box::into_raw in aerodash_policy_new.
        drop(unsafe { alloc::boxed::Box::from_raw(policy) });
    }
}

/// Copies the most recent error message (UTF-8, NUL-terminated, cut to fit) into `buf` of
/// `len` bytes and returns the message's full length in bytes (without the NUL), like `snprintf`;
/// 0 if no error happened yet. `buf` may be NULL when `len` is 0, to ask for the length.
///
/// # Safety
/// `buf` must point to `len` writable bytes unless `len` is 0.
#[no_mangle]
pub unsafe extern "C" fn aerodash_policy_last_error(buf: *mut c_char, len: usize) -> usize {
    LAST_ERROR.with(|(n, msg)| {
        if !buf.is_null() && len > 0 {
            let k = (*n).min(len - 1);
            // SAFETY: the caller guarantees `len` writable bytes; k + 1 ≤ len.
            unsafe {
                core::ptr::copy_nonoverlapping(msg.as_ptr(), buf as *mut u8, k);
                *buf.add(k) = 0;
            }
        }
        *n
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::string::String;
    use std::vec::Vec;

    /// The error slot is process-wide: tests that use it take turns.
    static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

    fn last_error() -> String {
        let n = unsafe { aerodash_policy_last_error(core::ptr::null_mut(), 0) };
        let mut buf = std::vec![0 as c_char; n + 1];
        let m = unsafe { aerodash_policy_last_error(buf.as_mut_ptr(), buf.len()) };
        assert_eq!(m, n);
        let bytes: Vec<u8> = buf[..n].iter().map(|&c| c as u8).collect();
        String::from_utf8(bytes).unwrap()
    }

    #[test]
    fn errors_are_reported_through_last_error() {
        let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let p = unsafe { aerodash_policy_new(b"nonsense".as_ptr(), 8) };
        assert!(p.is_null());
        let e = last_error();
        assert!(e.starts_with("aerodash_policy_new:") && e.contains("header length"), "{e}");
        // A short buffer gets a cut, NUL-terminated prefix and the full length back.
        let mut small = [1 as c_char; 6];
        let n = unsafe { aerodash_policy_last_error(small.as_mut_ptr(), small.len()) };
        assert_eq!(n, e.len());
        assert_eq!(small[5], 0);
        assert_eq!(small[..5].iter().map(|&c| c as u8).collect::<Vec<u8>>(), e.as_bytes()[..5]);
        assert!(unsafe { aerodash_policy_new(core::ptr::null(), 0) }.is_null());
        assert!(last_error().contains("NULL"));
        assert_eq!(
            unsafe {
                aerodash_policy_act(
                    core::ptr::null_mut(),
                    [0.0; OBS_DIM].as_ptr(),
                    0.0,
                    [0.0f32; 4].as_mut_ptr(),
                    core::ptr::null_mut(),
                )
            },
            -1
        );
        unsafe { aerodash_policy_free(core::ptr::null_mut()) };
    }

    #[test]
    fn long_messages_are_cut_on_a_character_boundary() {
        let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
        let long: String = "é".repeat(400); // 800 bytes
        set_error(format_args!("{long}"));
        let e = last_error();
        assert_eq!(e.len(), ERROR_CAPACITY);
        assert!(e.chars().all(|c| c == 'é'));
    }

    #[test]
    fn the_header_declares_every_exported_function_and_no_other() {
        let header = include_str!("../include/aerodash_policy.h");
        let source = include_str!("ffi.rs");
        let exported: Vec<&str> = source
            .lines()
            .filter_map(|l| {
                l.trim_start()
                    .strip_prefix("pub unsafe extern \"C\" fn ")
                    .or_else(|| l.trim_start().strip_prefix("pub extern \"C\" fn "))
            })
            .filter_map(|rest| rest.split('(').next())
            .collect();
        assert_eq!(exported.len(), 4, "{exported:?}");
        for name in &exported {
            assert!(header.contains(&std::format!("{name}(")), "header lacks {name}");
        }
        // Every function the header declares exists here.
        for decl in header.split("aerodash_policy_").skip(1) {
            let name: String = decl.chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            let full = std::format!("aerodash_policy_{name}");
            let is_call = decl[name.len()..].starts_with('(');
            if is_call {
                assert!(exported.contains(&full.as_str()), "header declares {full}, the crate does not export it");
            }
        }
        assert!(header.contains(&std::format!("#define AERODASH_POLICY_OBS_DIM {OBS_DIM}")));
        assert!(header.contains(&std::format!("#define AERODASH_POLICY_ACT_DIM {ACT_DIM}")));
        assert!(header.contains(&std::format!("#define AERODASH_POLICY_ABI_VERSION {ABI_VERSION}")));
        assert!(header.contains(&std::format!("#define AERODASH_POLICY_FORMAT \"{}\"", crate::FORMAT)));
        // The declaration carries the goal heading after the observation.
        assert!(
            header.contains(
                "int32_t aerodash_policy_act(AerodashPolicy *policy, const float *obs_world, float goal_yaw_rad,"
            ),
            "aerodash_policy_act's declaration"
        );
    }
}
