//! The device protocol's cost per frame: encoding and decoding a 7-joint
//! STATE (positions, velocities, efforts, wrench: 260 bytes of payload) with
//! the CRC alone and with the per-session HMAC-SHA-256 tag (runtime::auth).
//! Run: `cargo bench -p exorehab-core --bench protocol` (docs/protocol.md
//! quotes it).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use exorehab_core::runtime::auth::{PresharedKey, NONCE};
use exorehab_core::runtime::protocol::{self, decode_with, encode_with, MessageType, Writer, MAX_FRAME};

fn state_payload() -> Vec<u8> {
    let mut buf = vec![0u8; MAX_FRAME];
    let mut w = Writer::new(&mut buf);
    let q = [0.1; 7];
    protocol::write_state(&mut w, 0, &q, Some(&q), Some(&q), Some(&[1.0; 6]), None, None).unwrap();
    let n = w.len();
    buf.truncate(n);
    buf
}

fn bench(c: &mut Criterion) {
    let payload = state_payload();
    let key = PresharedKey::from_hex(&"3c".repeat(32), "bench").unwrap().session(&[9; NONCE]);
    let mut g = c.benchmark_group("protocol_state_7_joints");
    for (label, k) in [("crc", None), ("crc+hmac", Some(&key))] {
        let mut out = vec![0u8; MAX_FRAME];
        g.bench_function(format!("encode {label}"), |b| {
            b.iter(|| encode_with(&mut out, MessageType::State, black_box(42), 7, black_box(&payload), k).unwrap())
        });
        let len = encode_with(&mut out, MessageType::State, 42, 7, &payload, k).unwrap();
        let frame = out[..len].to_vec();
        g.bench_function(format!("decode {label}"), |b| b.iter(|| decode_with(black_box(&frame), k).unwrap().0.seq));
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
