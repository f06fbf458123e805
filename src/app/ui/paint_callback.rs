//! Draws a snapshot through the GPU mesh renderer ([`crate::gpu::MeshRenderer`]) from an egui
//! paint callback.
//!
//! The renderers live in egui_wgpu's callback resources (one per canvas slot: the main view
//! and, when comparing, the second snapshot), created on first use from the device and the
//! target format that eframe renders into. Each frame the callback carries an O(1) clone of the
//! snapshot and the view; `prepare` uploads what changed, `paint` draws into egui's render pass,
//! whose viewport egui_wgpu sets to the callback's rectangle.

use std::collections::HashMap;

use egui_wgpu::wgpu;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::canvas::Canvas;
use crate::gpu::{DrawOptions, FrameStats, MeshRenderer};
use crate::stroke::View;

/// Which canvas area a renderer serves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Slot {
    Main,
    Second,
}

/// The renderers, kept in egui_wgpu's callback resources.
pub struct Renderers {
    format: wgpu::TextureFormat,
    samples: u32,
    slots: HashMap<Slot, MeshRenderer>,
}

impl Renderers {
    pub fn new(format: wgpu::TextureFormat, samples: u32) -> Renderers {
        Renderers {
            format,
            samples,
            slots: HashMap::new(),
        }
    }
}

/// Registers the renderers with an eframe wgpu render state (at start-up).
pub fn install(state: &egui_wgpu::RenderState) {
    let mut renderer = state.renderer.write();
    renderer
        .callback_resources
        .insert(Renderers::new(state.target_format, 1));
}

/// What the last prepare of a slot took on the CPU and what it drew (for the status bar and
/// the frame-time measurement).
#[derive(Clone, Copy, Debug, Default)]
pub struct PrepareReport {
    pub cpu: Duration,
    pub stats: Option<FrameStats>,
}

/// One frame's drawing of one snapshot.
pub struct CanvasCallback {
    pub slot: Slot,
    pub canvas: Canvas,
    pub view: View,
    pub options: DrawOptions,
    pub report: Arc<Mutex<PrepareReport>>,
}

impl egui_wgpu::CallbackTrait for CanvasCallback {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        let Some(renderers) = resources.get_mut::<Renderers>() else {
            return Vec::new();
        };
        let (format, samples) = (renderers.format, renderers.samples);
        let renderer = renderers
            .slots
            .entry(self.slot)
            .or_insert_with(|| MeshRenderer::new(device, format, samples));
        let start = Instant::now();
        let stats = renderer.prepare(device, queue, &self.canvas, &self.view, &self.options);
        if let Ok(mut r) = self.report.lock() {
            *r = PrepareReport {
                cpu: start.elapsed(),
                stats: Some(stats),
            };
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &egui_wgpu::CallbackResources,
    ) {
        if let Some(r) = resources
            .get::<Renderers>()
            .and_then(|r| r.slots.get(&self.slot))
        {
            r.paint(pass);
        }
    }
}
