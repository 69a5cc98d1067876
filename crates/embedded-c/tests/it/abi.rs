//! The C ABI from Rust: storage checks, status codes and the error details, and that a
//! handle steps like the Rust controller it wraps.
#![allow(missing_docs, clippy::unwrap_used, unsafe_code)]

use prescribed_embedded::*;

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn list() -> Vec<f64> {
    let mut w0 = [0.0; 40];
    w0[0] = 2.0;
    w0[1] = 1.0;
    let s = embedded::Settings::<40>::pp(w0).unwrap();
    let mut out = vec![0.0; s.flat_len()];
    s.to_flat(&mut out).unwrap();
    out
}

#[repr(C, align(64))]
struct Storage([u8; 1 << 17]);

#[test]
fn init_checks_its_arguments_and_steps() {
    let l = list();
    let mut st = Box::new(Storage([0; 1 << 17]));
    assert!(pp_controller_size() <= std::mem::size_of::<Storage>());
    assert!(pp_controller_align() <= 64);
    let mut h: *mut PpController = std::ptr::null_mut();
    let mut e = PpErrorInfo {
        status: PpStatus::Ok,
        index: 0,
        time: 0.0,
        value: 0.0,
        bound: 0.0,
    };
    let p = st.0.as_mut_ptr().cast();
    unsafe {
        // Too small, misaligned, null.
        assert_eq!(
            pp_controller_init(p, 16, l.as_ptr(), l.len(), true, false, &mut h, &mut e),
            PpStatus::InvalidArgument
        );
        assert!(h.is_null());
        assert_eq!(
            pp_controller_init(
                st.0.as_mut_ptr().add(1).cast(),
                (1 << 17) - 1,
                l.as_ptr(),
                l.len(),
                true,
                false,
                &mut h,
                &mut e
            ),
            PpStatus::InvalidArgument
        );
        assert_eq!(
            pp_controller_init(p, 1 << 17, std::ptr::null(), 5, true, false, &mut h, &mut e),
            PpStatus::InvalidArgument
        );
        // A bad entry is named.
        let mut bad = l.clone();
        bad[embedded::layout::ALPHA] = -1.0;
        assert_eq!(
            pp_controller_init(
                p,
                1 << 17,
                bad.as_ptr(),
                bad.len(),
                true,
                false,
                &mut h,
                &mut e
            ),
            PpStatus::InvalidSetting
        );
        assert_eq!(e.index, embedded::layout::ALPHA as i64);
        // SV-max with learning on is unsupported, fine with learning off.
        let mut sv = l.clone();
        sv[embedded::layout::RECORDER] = 0.0;
        sv[embedded::layout::RECORDER + 1] = 0.1;
        sv[embedded::layout::RECORDER + 2] = 0.0;
        assert_eq!(
            pp_controller_init(
                p,
                1 << 17,
                sv.as_ptr(),
                sv.len(),
                true,
                false,
                &mut h,
                &mut e
            ),
            PpStatus::Unsupported
        );
        assert_eq!(e.index, embedded::layout::RECORDER as i64);
        assert_eq!(
            pp_controller_init(
                p,
                1 << 17,
                sv.as_ptr(),
                sv.len(),
                false,
                true,
                &mut h,
                &mut e
            ),
            PpStatus::Ok
        );
        // A good one steps like the Rust controller.
        assert_eq!(
            pp_controller_init(p, 1 << 17, l.as_ptr(), l.len(), true, false, &mut h, &mut e),
            PpStatus::Ok
        );
        let s = embedded::Settings::<40>::from_flat(&l).unwrap();
        let mut rust =
            embedded::Controller::<40, 32>::new(&s, true, embedded::Start::Initial).unwrap();
        let mut x = [0.4, 1.1, 0.0, 0.0];
        for i in 0..500 {
            let t = i as f64 * 1e-3;
            // Near the reference (the comparison needs no plant).
            let r = embedded::reference(t);
            x = [r[0] - 0.05, r[1] + 0.05, r[2], r[3] + 0.01];
            let mut u = [0.0; 2];
            assert_eq!(
                pp_controller_step(h, t, x.as_ptr(), 1e-3, u.as_mut_ptr()),
                PpStatus::Ok
            );
            let v = rust.step(t, &x, 1e-3).unwrap();
            assert_eq!(bits(&u), bits(&v));
        }
        let mut w = [0.0; 40];
        assert_eq!(pp_controller_weights(h, w.as_mut_ptr(), 40), 23);
        assert_eq!(bits(&w[..23]), bits(rust.weights()));
        assert_eq!(pp_controller_stored(h), 5);
        // Failures: non-finite state, barrier crossed (e1 = 0.3 against 0.2 rho_1), dt <= 0.
        let mut u = [7.0; 2];
        let nan = [f64::NAN, 0.0, 0.0, 0.0];
        assert_eq!(
            pp_controller_step(h, 0.6, nan.as_ptr(), 1e-3, u.as_mut_ptr()),
            PpStatus::NonFinite
        );
        pp_controller_last_error(h, &mut e);
        assert_eq!((e.status, e.index), (PpStatus::NonFinite, 1));
        assert_eq!(bits(&u), bits(&[7.0; 2]));
        let far = [0.5 + 0.3, 1.0, 0.0, 0.0];
        assert_eq!(
            pp_controller_step(h, 0.0, far.as_ptr(), 1e-3, u.as_mut_ptr()),
            PpStatus::BarrierCrossed
        );
        pp_controller_last_error(h, &mut e);
        assert_eq!(e.index, 1);
        assert!((e.bound - 0.2 * 1.0471975511965976).abs() < 1e-12);
        assert_eq!(
            pp_controller_step(h, 0.6, x.as_ptr(), 0.0, u.as_mut_ptr()),
            PpStatus::InvalidSetting
        );
        assert_eq!(
            pp_controller_step(h, 0.6, x.as_ptr(), 10.0, u.as_mut_ptr()),
            PpStatus::StepTooLarge
        );
        assert_eq!(
            pp_controller_step(std::ptr::null_mut(), 0.6, x.as_ptr(), 1e-3, u.as_mut_ptr()),
            PpStatus::InvalidArgument
        );
        assert_eq!(
            pp_controller_step(h, 0.6, std::ptr::null(), 1e-3, u.as_mut_ptr()),
            PpStatus::InvalidArgument
        );
        assert_eq!(
            pp_controller_set_weights(h, w.as_ptr(), 22),
            PpStatus::InvalidSetting
        );
        let name = std::ffi::CStr::from_ptr(pp_status_name(5))
            .to_str()
            .unwrap();
        assert_eq!(name, "barrier crossed");
        assert_eq!(
            std::ffi::CStr::from_ptr(pp_status_name(99))
                .to_str()
                .unwrap(),
            "unknown status"
        );
    }
}
