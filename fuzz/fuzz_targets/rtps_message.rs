//! A datagram decoded as RustDDS's receive path decodes each one
//! (patches/rustdds): any bytes, no panic, no unbounded allocation.
#![no_main]

libfuzzer_sys::fuzz_target!(|datagram: &[u8]| {
    let _ = rustdds::fuzz::decode_rtps_message(datagram);
});
