//! The animation cache the renderer reads, and Wavefront OBJ export.
//!
//! Cache layout, all little-endian, version 1:
//!
//! | bytes | field |
//! |---|---|
//! | 8 | magic `LLCLOTH\0` |
//! | 4 | u32 version (1) |
//! | 4 | u32 n_vertices |
//! | 4 | u32 n_triangles |
//! | 4 | u32 n_across (vertices across the width) |
//! | 4 | u32 n_along (vertices along the length) |
//! | 8 | f64 frame_dt_s (time between frames) |
//! | 4 | u32 n_frames |
//! | 12·n_triangles | triangles, 3 × u32 vertex indices each, counter-clockwise seen from the front |
//! | per frame | f64 time_s, then n_vertices × 3 f32 positions (m), then n_vertices × 3 f32 unit normals |
//!
//! Vertex order is row-major along the length (index = row · n_across + col), world frame y up.
//! Positions are stored as f32 (the renderer's precision); the simulation runs in f64.

use std::io::{Read, Seek, SeekFrom, Write};

use glam::DVec3;

/// The cache's magic bytes.
pub const CACHE_MAGIC: [u8; 8] = *b"LLCLOTH\0";
/// The cache format version this crate writes and reads.
pub const CACHE_VERSION: u32 = 1;
/// Byte offset of the n_frames field.
const N_FRAMES_OFFSET: u64 = 8 + 4 * 5 + 8;

/// What could go wrong reading or writing a cache.
#[derive(Debug, thiserror::Error)]
pub enum CacheError {
    #[error("i/o: {0}")]
    Io(#[from] std::io::Error),
    #[error("not a lacelab cloth cache (bad magic bytes)")]
    BadMagic,
    #[error("cache version {found} is not supported (this build reads {CACHE_VERSION})")]
    UnsupportedVersion { found: u32 },
    #[error("frame {frame} has {got} vertices, the cache {expected}")]
    WrongVertexCount {
        frame: usize,
        got: usize,
        expected: usize,
    },
    #[error("triangle {triangle} names vertex {vertex}, past the {n_vertices} vertices")]
    BadTriangle {
        triangle: usize,
        vertex: u32,
        n_vertices: usize,
    },
}

/// The fixed part of a cache.
#[derive(Debug, Clone, PartialEq)]
pub struct CacheHeader {
    pub n_across: u32,
    pub n_along: u32,
    pub frame_dt_s: f64,
    pub triangles: Vec<[u32; 3]>,
}

/// One frame as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct CacheFrame {
    pub time_s: f64,
    pub positions: Vec<[f32; 3]>,
    pub normals: Vec<[f32; 3]>,
}

/// A whole cache in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct AnimationCache {
    pub header: CacheHeader,
    pub frames: Vec<CacheFrame>,
}

/// Writes a cache frame by frame; [`CacheWriter::finish`] records the frame count.
#[derive(Debug)]
pub struct CacheWriter<W: Write + Seek> {
    out: W,
    n_vertices: usize,
    n_frames: u32,
}

impl<W: Write + Seek> CacheWriter<W> {
    /// Writes the header and triangles.
    pub fn new(mut out: W, header: &CacheHeader) -> Result<Self, CacheError> {
        let n_vertices = (header.n_across as usize) * (header.n_along as usize);
        for (t, tri) in header.triangles.iter().enumerate() {
            if let Some(&vertex) = tri.iter().find(|&&v| v as usize >= n_vertices) {
                return Err(CacheError::BadTriangle {
                    triangle: t,
                    vertex,
                    n_vertices,
                });
            }
        }
        out.write_all(&CACHE_MAGIC)?;
        for v in [
            CACHE_VERSION,
            n_vertices as u32,
            header.triangles.len() as u32,
            header.n_across,
            header.n_along,
        ] {
            out.write_all(&v.to_le_bytes())?;
        }
        out.write_all(&header.frame_dt_s.to_le_bytes())?;
        out.write_all(&0u32.to_le_bytes())?;
        let mut buf = Vec::with_capacity(12 * header.triangles.len());
        for tri in &header.triangles {
            for v in tri {
                buf.extend_from_slice(&v.to_le_bytes());
            }
        }
        out.write_all(&buf)?;
        Ok(Self {
            out,
            n_vertices,
            n_frames: 0,
        })
    }

    /// Appends one frame.
    pub fn write_frame(
        &mut self,
        time_s: f64,
        positions: &[DVec3],
        normals: &[DVec3],
    ) -> Result<(), CacheError> {
        for got in [positions.len(), normals.len()] {
            if got != self.n_vertices {
                return Err(CacheError::WrongVertexCount {
                    frame: self.n_frames as usize,
                    got,
                    expected: self.n_vertices,
                });
            }
        }
        let mut buf = Vec::with_capacity(8 + 24 * self.n_vertices);
        buf.extend_from_slice(&time_s.to_le_bytes());
        for list in [positions, normals] {
            for p in list {
                for c in p.to_array() {
                    buf.extend_from_slice(&(c as f32).to_le_bytes());
                }
            }
        }
        self.out.write_all(&buf)?;
        self.n_frames += 1;
        Ok(())
    }

    /// Records the frame count and returns the writer.
    pub fn finish(mut self) -> Result<W, CacheError> {
        let end = self.out.stream_position()?;
        self.out.seek(SeekFrom::Start(N_FRAMES_OFFSET))?;
        self.out.write_all(&self.n_frames.to_le_bytes())?;
        self.out.seek(SeekFrom::Start(end))?;
        self.out.flush()?;
        Ok(self.out)
    }
}

fn read_u32(r: &mut impl Read) -> Result<u32, CacheError> {
    let mut b = [0; 4];
    r.read_exact(&mut b)?;
    Ok(u32::from_le_bytes(b))
}

fn read_f64(r: &mut impl Read) -> Result<f64, CacheError> {
    let mut b = [0; 8];
    r.read_exact(&mut b)?;
    Ok(f64::from_le_bytes(b))
}

/// Largest number of elements reserved ahead of the data: a count declared in the header is
/// trusted only as far as the bytes actually read, so a corrupt count cannot allocate more
/// than the input holds (plus this).
const MAX_RESERVE: usize = 1 << 16;

/// Read exactly `len` bytes, growing the buffer only as they arrive.
fn read_bytes(r: &mut impl Read, len: u64) -> Result<Vec<u8>, CacheError> {
    let mut bytes = Vec::with_capacity(len.min(MAX_RESERVE as u64) as usize);
    r.take(len).read_to_end(&mut bytes)?;
    if (bytes.len() as u64) < len {
        return Err(std::io::Error::from(std::io::ErrorKind::UnexpectedEof).into());
    }
    Ok(bytes)
}

fn read_vec3s(r: &mut impl Read, n: usize) -> Result<Vec<[f32; 3]>, CacheError> {
    let bytes = read_bytes(r, 12 * n as u64)?;
    Ok(bytes
        .chunks_exact(12)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect())
}

/// Reads a whole cache.
pub fn read_cache(mut r: impl Read) -> Result<AnimationCache, CacheError> {
    let mut magic = [0; 8];
    r.read_exact(&mut magic)?;
    if magic != CACHE_MAGIC {
        return Err(CacheError::BadMagic);
    }
    let version = read_u32(&mut r)?;
    if version != CACHE_VERSION {
        return Err(CacheError::UnsupportedVersion { found: version });
    }
    let n_vertices = read_u32(&mut r)? as usize;
    let n_triangles = read_u32(&mut r)? as usize;
    let n_across = read_u32(&mut r)?;
    let n_along = read_u32(&mut r)?;
    if n_across as usize * n_along as usize != n_vertices {
        return Err(CacheError::WrongVertexCount {
            frame: 0,
            got: n_vertices,
            expected: n_across as usize * n_along as usize,
        });
    }
    let frame_dt_s = read_f64(&mut r)?;
    let n_frames = read_u32(&mut r)? as usize;
    let mut triangles = Vec::with_capacity(n_triangles.min(MAX_RESERVE));
    for t in 0..n_triangles {
        let tri = [read_u32(&mut r)?, read_u32(&mut r)?, read_u32(&mut r)?];
        if let Some(&vertex) = tri.iter().find(|&&v| v as usize >= n_vertices) {
            return Err(CacheError::BadTriangle {
                triangle: t,
                vertex,
                n_vertices,
            });
        }
        triangles.push(tri);
    }
    let mut frames = Vec::with_capacity(n_frames.min(MAX_RESERVE));
    for _ in 0..n_frames {
        let time_s = read_f64(&mut r)?;
        let positions = read_vec3s(&mut r, n_vertices)?;
        let normals = read_vec3s(&mut r, n_vertices)?;
        frames.push(CacheFrame {
            time_s,
            positions,
            normals,
        });
    }
    Ok(AnimationCache {
        header: CacheHeader {
            n_across,
            n_along,
            frame_dt_s,
            triangles,
        },
        frames,
    })
}

/// Writes positions as a Wavefront OBJ: `v` lines in vertex order (row-major along the
/// length: index = row · n_across + col), `vn` lines with the area-weighted vertex normals in
/// the same order, faces `f a//a b//b c//c` (1-based).
pub fn write_obj(
    mut out: impl Write,
    positions: &[DVec3],
    triangles: &[[u32; 3]],
) -> std::io::Result<()> {
    let normals = crate::solver::vertex_normals(positions, triangles);
    writeln!(
        out,
        "# lacelab cloth: {} vertices, row-major along the length",
        positions.len()
    )?;
    for p in positions {
        writeln!(out, "v {} {} {}", p.x, p.y, p.z)?;
    }
    for n in &normals {
        writeln!(out, "vn {} {} {}", n.x, n.y, n.z)?;
    }
    for t in triangles {
        let [a, b, c] = t.map(|k| k + 1);
        writeln!(out, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    fn header() -> CacheHeader {
        CacheHeader {
            n_across: 2,
            n_along: 2,
            frame_dt_s: 1.0 / 30.0,
            triangles: vec![[0, 1, 3], [0, 3, 2]],
        }
    }

    /// A header with the given counts, followed by `tail`.
    fn declared(
        n_triangles: u32,
        n_across: u32,
        n_along: u32,
        n_frames: u32,
        tail: &[u8],
    ) -> Vec<u8> {
        let mut bytes = CACHE_MAGIC.to_vec();
        let n_vertices = n_across.wrapping_mul(n_along);
        for v in [CACHE_VERSION, n_vertices, n_triangles, n_across, n_along] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.extend_from_slice(&(1.0f64 / 30.0).to_le_bytes());
        bytes.extend_from_slice(&n_frames.to_le_bytes());
        bytes.extend_from_slice(tail);
        bytes
    }

    #[test]
    fn declared_counts_past_the_data_are_refused_without_allocating_them() {
        // 4·10⁹ triangles (48 GB), 65535² vertices per frame (51 GB), 4·10⁹ frames: each would
        // abort on allocation if the header were trusted before the data is read.
        for bytes in [
            declared(u32::MAX, 1, 1, 1, &[0; 12]),
            declared(0, 65_535, 65_535, 1, &[0; 64]),
            declared(0, 0, 0, u32::MAX, &[0; 64]),
        ] {
            let err = read_cache(bytes.as_slice()).expect_err("truncated");
            assert!(
                matches!(&err, CacheError::Io(e) if e.kind() == std::io::ErrorKind::UnexpectedEof),
                "{err}"
            );
        }
    }

    #[test]
    fn cache_round_trips() {
        let mut w = CacheWriter::new(Cursor::new(Vec::new()), &header()).expect("header");
        let frames: Vec<(f64, Vec<DVec3>)> = (0..3)
            .map(|k| {
                (
                    k as f64 / 30.0,
                    (0..4)
                        .map(|i| DVec3::new(i as f64, k as f64 * 0.25, -0.5))
                        .collect(),
                )
            })
            .collect();
        let normals = vec![DVec3::Z; 4];
        for (t, p) in &frames {
            w.write_frame(*t, p, &normals).expect("frame");
        }
        let bytes = w.finish().expect("finish").into_inner();
        let cache = read_cache(Cursor::new(bytes)).expect("read");
        assert_eq!(cache.header, header());
        assert_eq!(cache.frames.len(), 3);
        for ((t, p), f) in frames.iter().zip(&cache.frames) {
            assert_eq!(f.time_s, *t);
            for (a, b) in p.iter().zip(&f.positions) {
                assert_eq!([a.x as f32, a.y as f32, a.z as f32], *b);
            }
            assert!(f.normals.iter().all(|n| *n == [0.0, 0.0, 1.0]));
        }
    }

    #[test]
    fn reader_rejects_bad_magic_version_and_truncation() {
        let w = CacheWriter::new(Cursor::new(Vec::new()), &header()).expect("header");
        let bytes = w.finish().expect("finish").into_inner();
        let mut bad = bytes.clone();
        bad[0] = b'X';
        assert!(matches!(
            read_cache(Cursor::new(bad)),
            Err(CacheError::BadMagic)
        ));
        let mut v2 = bytes.clone();
        v2[8] = 2;
        assert!(matches!(
            read_cache(Cursor::new(v2)),
            Err(CacheError::UnsupportedVersion { found: 2 })
        ));
        let short = bytes[..bytes.len() - 3].to_vec();
        assert!(matches!(
            read_cache(Cursor::new(short)),
            Err(CacheError::Io(_))
        ));
    }

    #[test]
    fn writer_rejects_wrong_vertex_count() {
        let mut w = CacheWriter::new(Cursor::new(Vec::new()), &header()).expect("header");
        let err = w.write_frame(0.0, &[DVec3::ZERO; 3], &[DVec3::Z; 3]);
        assert!(matches!(
            err,
            Err(CacheError::WrongVertexCount {
                got: 3,
                expected: 4,
                ..
            })
        ));
    }
}
