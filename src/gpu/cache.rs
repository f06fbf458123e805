//! The resident chunks: one vertex buffer per [`ChunkId`], kept while the cache holds the
//! chunk (whose handle keeps the trie node, so the id cannot be reused), and evicted by least
//! recent use once their bytes pass the budget.

use std::collections::HashMap;
use std::time::Instant;

use wgpu::util::DeviceExt;

use super::FrameStats;
use super::geometry::{Cluster, chunk_mesh};
use crate::canvas::{Bounds, Chunk, ChunkId, ChunkRef};

/// A chunk on the GPU.
pub(crate) struct Resident {
    /// Keeps the node alive (so its id stays unique) and its triangles readable for frames
    /// that draw it from f64 positions.
    pub chunk: Chunk,
    pub buffer: wgpu::Buffer,
    pub vertices: u32,
    pub bounds: Bounds,
    /// The clusters, in buffer order (see `geometry::chunk_mesh`).
    pub clusters: Vec<Cluster>,
    /// The chunk slots of each cluster's triangles.
    pub slots: Vec<Vec<u16>>,
    pub bytes: u64,
    /// The frame that last used it.
    last_used: u64,
}

pub(crate) struct ChunkCache {
    map: HashMap<ChunkId, Resident>,
    bytes: u64,
    pub budget: u64,
    frame: u64,
}

impl ChunkCache {
    pub fn new(budget: u64) -> ChunkCache {
        ChunkCache {
            map: HashMap::new(),
            bytes: 0,
            budget,
            frame: 0,
        }
    }

    pub fn begin_frame(&mut self) {
        self.frame += 1;
    }

    /// The resident copy of `chunk`, uploaded first if it is not resident (counted in
    /// `stats`). `None` for a chunk without triangles.
    pub fn get_or_upload(
        &mut self,
        device: &wgpu::Device,
        chunk: ChunkRef<'_>,
        stats: &mut FrameStats,
    ) -> Option<&Resident> {
        let frame = self.frame;
        let id = chunk.id();
        if !self.map.contains_key(&id) {
            let start = Instant::now();
            let mesh = chunk_mesh(chunk)?;
            stats.times.upload_mesh += start.elapsed();
            let start = Instant::now();
            let data: &[u8] = bytemuck::cast_slice(&mesh.vertices);
            let buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("tripaint chunk"),
                contents: data,
                usage: wgpu::BufferUsages::VERTEX,
            });
            stats.times.upload_buffer += start.elapsed();
            let bytes = data.len() as u64;
            stats.chunks_uploaded += 1;
            stats.bytes_uploaded += bytes;
            self.bytes += bytes;
            self.map.insert(
                id,
                Resident {
                    chunk: chunk.to_owned(),
                    buffer,
                    vertices: mesh.vertices.len() as u32,
                    bounds: mesh.bounds,
                    clusters: mesh.clusters,
                    slots: mesh.slots,
                    bytes,
                    last_used: frame,
                },
            );
        }
        let r = self.map.get_mut(&id)?;
        r.last_used = frame;
        Some(r)
    }

    /// Drops the least recently used chunks not used this frame until the resident bytes are
    /// within the budget (a frame that alone needs more keeps what it uses).
    pub fn evict(&mut self, stats: &mut FrameStats) {
        if self.bytes > self.budget {
            let mut old: Vec<(u64, ChunkId)> = self
                .map
                .iter()
                .filter(|(_, r)| r.last_used < self.frame)
                .map(|(&id, r)| (r.last_used, id))
                .collect();
            old.sort_unstable();
            for (_, id) in old {
                if self.bytes <= self.budget {
                    break;
                }
                if let Some(r) = self.map.remove(&id) {
                    self.bytes -= r.bytes;
                    stats.chunks_evicted += 1;
                }
            }
        }
        stats.resident_chunks = self.map.len();
        stats.resident_bytes = self.bytes;
    }

    /// Whether `id` is resident.
    pub fn contains(&self, id: ChunkId) -> bool {
        self.map.contains_key(&id)
    }
}
