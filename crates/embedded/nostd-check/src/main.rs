//! One step of the paper's controller (the paper's basis, W = 0, learning on with the
//! schedule recorder) in a program without std: exit status 0 if it returns a finite torque
//! equal to the feedforward (W = 0 gives mu = 0).
#![no_std]
#![no_main]

use embedded::{Controller, Settings, Start};

// The C library's start-up code calls `main`; nothing of it is used otherwise.
#[link(name = "c")]
extern "C" {}

// The host's precompiled `core` refers to the unwinding personality routine (it is built with
// unwinding); with `panic = "abort"` nothing unwinds, so it is never called.
#[no_mangle]
extern "C" fn rust_eh_personality() {}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {}
}

#[no_mangle]
extern "C" fn main(_argc: i32, _argv: *const *const u8) -> i32 {
    let Ok(s) = Settings::<23>::pp([0.0; 23]) else {
        return 1;
    };
    let Ok(mut c) = Controller::<23, 25>::new(&s, true, Start::Initial) else {
        return 2;
    };
    let x = [0.4, 1.1, 0.0, 0.0];
    let Ok(control) = c.control(0.0, &x) else { return 3 };
    let Ok(u) = c.step(0.0, &x, 1e-3) else { return 4 };
    let same = u[0].to_bits() == control.u[0].to_bits() && u[1].to_bits() == control.u[1].to_bits();
    if same && u.iter().all(|v| v.is_finite()) && control.mu == [0.0, 0.0] && c.stored() == 1 {
        0
    } else {
        5
    }
}
