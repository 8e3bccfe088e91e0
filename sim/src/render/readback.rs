//! Getting a texture's pixels back to the CPU: the padded-row copy, `map_async`, `poll` dance.

use super::error::{RenderError, gpu};

/// A mappable buffer sized for one 4-byte-per-texel texture, and its row layout.
pub(crate) struct ReadbackBuffer {
    buffer: wgpu::Buffer,
    width: u32,
    height: u32,
    /// Bytes of one image row in the buffer, padded up to a multiple of 256.
    padded_bytes_per_row: u32,
}

const BYTES_PER_TEXEL: u32 = 4;

impl ReadbackBuffer {
    pub fn new(device: &wgpu::Device, width: u32, height: u32, label: &str) -> Self {
        // A texture-to-buffer copy must start every row at a multiple of 256 bytes
        // (COPY_BYTES_PER_ROW_ALIGNMENT); the padding is dropped when reading.
        let unpadded = width * BYTES_PER_TEXEL;
        let padded_bytes_per_row = unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: u64::from(padded_bytes_per_row) * u64::from(height),
            // MAP_READ buffers may only also be COPY_DST: this one exists to be copied into
            // and read by the CPU.
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        ReadbackBuffer {
            buffer,
            width,
            height,
            padded_bytes_per_row,
        }
    }

    /// Records the copy of `texture` into this buffer.
    pub fn copy_from(&self, encoder: &mut wgpu::CommandEncoder, texture: &wgpu::Texture) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_bytes_per_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
    }
}

/// Waits for `submission` and hands each buffer's unpadded rows to `read` (buffer index,
/// row index, row bytes), then unmaps them for the next frame.
pub(crate) fn read_all(
    device: &wgpu::Device,
    submission: wgpu::SubmissionIndex,
    buffers: &[&ReadbackBuffer],
    mut read: impl FnMut(usize, usize, &[u8]),
) -> Result<(), RenderError> {
    // Ask for every mapping first; the callbacks fire during the poll below, once the GPU has
    // finished the copies (mapping is asynchronous by WebGPU's design).
    let (tx, rx) = std::sync::mpsc::channel();
    for (i, b) in buffers.iter().enumerate() {
        let tx = tx.clone();
        b.buffer
            .slice(..)
            .map_async(wgpu::MapMode::Read, move |result| {
                // The receiver outlives the poll below; a failed send only means we gave up.
                let _ = tx.send((i, result));
            });
    }
    drop(tx);
    // Block until this submission (render + copies) is done and the map callbacks have run.
    device
        .poll(wgpu::PollType::Wait {
            submission_index: Some(submission),
            timeout: None,
        })
        .map_err(|e| gpu("waiting for the frame", e))?;
    let mut mapped = vec![false; buffers.len()];
    for (i, result) in rx.try_iter() {
        result.map_err(|e| gpu("mapping the readback buffer", e))?;
        mapped[i] = true;
    }
    if let Some(i) = mapped.iter().position(|m| !m) {
        return Err(gpu(
            "mapping the readback buffer",
            format!("buffer {i} was not mapped after the poll"),
        ));
    }
    for (i, b) in buffers.iter().enumerate() {
        {
            let view = b
                .buffer
                .slice(..)
                .get_mapped_range()
                .map_err(|e| gpu("reading the readback buffer", e))?;
            let row_bytes = (b.width * BYTES_PER_TEXEL) as usize;
            for (j, row) in view
                .chunks_exact(b.padded_bytes_per_row as usize)
                .enumerate()
            {
                read(i, j, &row[..row_bytes]);
            }
        } // the mapped view must be dropped before unmapping
        // Unmap so the next frame's copy may write the buffer again.
        b.buffer.unmap();
    }
    Ok(())
}
