//! The detector's SSD anchors (MediaPipe's `SsdAnchorsCalculator` with the options of
//! its `pose_detection` graph: 224² input, strides 8, 16, 32, 32, 32, one aspect ratio
//! with its interpolated twin, fixed anchor size, centred offsets).

/// Detector input side, pixels.
pub const DETECTOR_SIDE: usize = 224;

/// Strides of the five anchor layers; layers of equal stride share one grid.
const STRIDES: [usize; 5] = [8, 16, 32, 32, 32];

/// Anchors per grid cell contributed by each layer (the aspect ratio 1 and its
/// interpolated-scale twin).
const ANCHORS_PER_LAYER: usize = 2;

/// An anchor centre in the detector's input, normalised to [0, 1]. With a fixed anchor
/// size every anchor's width and height are 1, so only the centre is kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchor {
    pub x: f32,
    pub y: f32,
}

/// The 2254 anchors in the order the detector scores them: layer groups of equal
/// stride, then rows, columns and the anchors of one cell.
pub fn ssd_anchors() -> Vec<Anchor> {
    let mut anchors = Vec::with_capacity(2254);
    let mut layer = 0;
    while layer < STRIDES.len() {
        let stride = STRIDES[layer];
        let mut per_cell = 0;
        while layer < STRIDES.len() && STRIDES[layer] == stride {
            per_cell += ANCHORS_PER_LAYER;
            layer += 1;
        }
        let side = DETECTOR_SIDE.div_ceil(stride);
        for row in 0..side {
            for col in 0..side {
                let x = (col as f32 + 0.5) / side as f32;
                let y = (row as f32 + 0.5) / side as f32;
                anchors.extend(std::iter::repeat_n(Anchor { x, y }, per_cell));
            }
        }
    }
    anchors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_anchors_are_the_detectors_2254() {
        let a = ssd_anchors();
        assert_eq!(a.len(), 2254);
        assert_eq!(a[0], Anchor { x: 0.5 / 28.0, y: 0.5 / 28.0 });
        assert_eq!(a[1], a[0]);
        // Stride 16 starts after 28·28·2 anchors; stride 32 (6 per cell) after 14·14·2 more.
        assert_eq!(a[1568], Anchor { x: 0.5 / 14.0, y: 0.5 / 14.0 });
        assert_eq!(a[1568 + 392], Anchor { x: 0.5 / 7.0, y: 0.5 / 7.0 });
        assert_eq!(a[1568 + 392 + 5], a[1568 + 392]);
        assert_ne!(a[1568 + 392 + 6], a[1568 + 392]);
    }
}
