//! A sequence of datagrams through RustDDS's receive path with a remote
//! participant matched (`rustdds::fuzz::Receiver`, patches/rustdds): any
//! bytes, no panic, no unbounded allocation, nothing sent.
#![no_main]

libfuzzer_sys::fuzz_target!(|input: &[u8]| {
    rustdds::fuzz::Receiver::run(input);
});
