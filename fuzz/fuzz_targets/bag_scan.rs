//! A bag file scanned as `bag info`, `bag recover` and `replay` read it
//! (nodes/graph/src/bag_scan.rs): any bytes, no panic, every length bounded.
#![no_main]

libfuzzer_sys::fuzz_target!(|file: &[u8]| {
    let _ = perpetua_graph::bag_scan::scan(file);
});
