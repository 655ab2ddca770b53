//! Grains: very small fines (0.76-2.54 mm) as instances on the exposed fines surface (the
//! paper's hair particle system), stored compactly.
//!
//! `grains.bin` layout, little-endian throughout:
//!
//! | offset | type | content |
//! |---|---|---|
//! | 0 | 4 bytes | magic `BGRN` |
//! | 4 | u32 | version = 1 |
//! | 8 | u64 | grain count N |
//! | 16 + 24 i | record | grain i |
//!
//! Record (24 bytes): position x, y, z (3 x f32, metres, world frame, the grain's centre on the
//! fines surface); orientation quaternion x, y, z, w (4 x i16, value / 32767, renormalise on
//! read); size (u16, micrometres, the sieve size: scale the library mesh by size / b of its
//! shape); shape id (u16, library index).

// A reader of untrusted files (issue 17): no unwrap, expect or unchecked indexing.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use ballast_shapes::Library;
use std::io::{self, Read, Write};

/// Magic bytes of `grains.bin`.
pub const MAGIC: &[u8; 4] = b"BGRN";
/// Format version of `grains.bin`.
pub const VERSION: u32 = 1;
/// Bytes per record.
pub const RECORD_BYTES: usize = 24;

/// One grain, in its stored (quantised) form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Grain {
    /// Position bits (f32), m.
    pub position: [u32; 3],
    /// Quaternion [x, y, z, w] x 32767.
    pub rotation: [i16; 4],
    /// Sieve size, micrometres.
    pub size_um: u16,
    /// Library shape id.
    pub shape: u16,
}

impl Grain {
    /// Quantises a grain: position (m), unit quaternion [x, y, z, w], size (m), shape id.
    pub fn new(p: [f64; 3], q: [f64; 4], size: f64, shape: u32) -> Self {
        let qi = |v: f64| (v.clamp(-1.0, 1.0) * 32767.0).round() as i16;
        Grain {
            position: [
                (p[0] as f32).to_bits(),
                (p[1] as f32).to_bits(),
                (p[2] as f32).to_bits(),
            ],
            rotation: [qi(q[0]), qi(q[1]), qi(q[2]), qi(q[3])],
            size_um: (size * 1e6).round().clamp(0.0, u16::MAX as f64) as u16,
            shape: shape.min(u16::MAX as u32) as u16,
        }
    }

    /// Position, m.
    pub fn position(&self) -> [f32; 3] {
        self.position.map(f32::from_bits)
    }

    /// Unit quaternion [x, y, z, w] (renormalised).
    pub fn rotation(&self) -> [f64; 4] {
        let q = self.rotation.map(|v| v as f64 / 32767.0);
        let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        q.map(|v| v / n)
    }

    /// Sieve size, m.
    pub fn size(&self) -> f64 {
        self.size_um as f64 * 1e-6
    }
}

/// All grains of a scene.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Grains {
    /// The grains, in generation order (grid row by row).
    pub items: Vec<Grain>,
}

impl Grains {
    /// Number of grains.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// True when there are none.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Solid volume of all grains (shape volume x (size / b)^3), m^3.
    ///
    /// Panics if a grain's shape id is not in `lib`; a read `grains.bin` is checked against its
    /// library where both are loaded (`ballast_dataset::saved`).
    #[allow(clippy::indexing_slicing)] // shape ids checked against the library (see above)
    pub fn solid_volume(&self, lib: &Library) -> f64 {
        self.items
            .iter()
            .map(|g| {
                let m = &lib.shapes[g.shape as usize].morphology;
                m.volume * (g.size() / m.b).powi(3)
            })
            .sum()
    }

    /// (size, mass) of every grain for rock of `density` kg/m^3. Panics as
    /// [`Grains::solid_volume`] does on a shape id outside `lib`.
    #[allow(clippy::indexing_slicing)] // shape ids checked against the library
    pub fn size_mass(&self, lib: &Library, density: f64) -> Vec<(f64, f64)> {
        self.items
            .iter()
            .map(|g| {
                let m = &lib.shapes[g.shape as usize].morphology;
                (g.size(), density * m.volume * (g.size() / m.b).powi(3))
            })
            .collect()
    }

    /// Writes the `grains.bin` format (module docs).
    pub fn write<W: Write>(&self, mut w: W) -> io::Result<()> {
        w.write_all(MAGIC)?;
        w.write_all(&VERSION.to_le_bytes())?;
        w.write_all(&(self.items.len() as u64).to_le_bytes())?;
        let mut buf = Vec::with_capacity(RECORD_BYTES * 4096);
        for chunk in self.items.chunks(4096) {
            buf.clear();
            for g in chunk {
                for p in g.position {
                    buf.extend_from_slice(&p.to_le_bytes());
                }
                for q in g.rotation {
                    buf.extend_from_slice(&q.to_le_bytes());
                }
                buf.extend_from_slice(&g.size_um.to_le_bytes());
                buf.extend_from_slice(&g.shape.to_le_bytes());
            }
            w.write_all(&buf)?;
        }
        Ok(())
    }

    /// Reads the `grains.bin` format. The count in the header is not trusted: memory grows
    /// with the records actually read, and a file that ends early is an error saying how many
    /// it held.
    pub fn read<R: Read>(mut r: R) -> io::Result<Self> {
        let bad = |m: String| io::Error::new(io::ErrorKind::InvalidData, m);
        let mut head = [0u8; 16];
        r.read_exact(&mut head)
            .map_err(|e| bad(format!("not a grains.bin file (no 16-byte header: {e})")))?;
        let [m0, m1, m2, m3, v0, v1, v2, v3, n @ ..] = head;
        if &[m0, m1, m2, m3] != MAGIC {
            return Err(bad("not a grains.bin file (bad magic)".into()));
        }
        let version = u32::from_le_bytes([v0, v1, v2, v3]);
        if version != VERSION {
            return Err(bad(format!(
                "grains.bin version {version}, expected {VERSION}"
            )));
        }
        let n = u64::from_le_bytes(n);
        // Preallocate at most 1.5 MB; a larger real file grows the vector as it is read.
        let mut items = Vec::with_capacity(n.min(1 << 16) as usize);
        let mut rec = [0u8; RECORD_BYTES];
        for i in 0..n {
            r.read_exact(&mut rec).map_err(|e| {
                if e.kind() == io::ErrorKind::UnexpectedEof {
                    bad(format!(
                        "the header claims {n} grains, but the file ends after {i} \
                         ({RECORD_BYTES} bytes each)"
                    ))
                } else {
                    e
                }
            })?;
            let at = |o: usize| rec.get(o..).unwrap_or_default();
            let word = |o: usize| at(o).first_chunk().copied().map_or(0, u32::from_le_bytes);
            let f = word;
            let s = |o: usize| at(o).first_chunk().copied().map_or(0, i16::from_le_bytes);
            let u = |o: usize| at(o).first_chunk().copied().map_or(0, u16::from_le_bytes);
            items.push(Grain {
                position: [f(0), f(4), f(8)],
                rotation: [s(12), s(14), s(16), s(18)],
                size_um: u(20),
                shape: u(22),
            });
        }
        Ok(Grains { items })
    }
}
