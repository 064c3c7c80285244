//! A sample's bytes decoded as every perpetua_msgs type, as a node decodes
//! what a subscription takes: any bytes, an error or a value, no panic.
#![no_main]

libfuzzer_sys::fuzz_target!(|payload: &[u8]| {
    macro_rules! decode {
        ($t:ty) => {
            let _ = perpetua_msgs::from_cdr::<$t>(payload);
        };
    }
    perpetua_msgs::for_each_type!(decode);
});
