//! `pose_models_load`, `person_photo_front` (the person found and segmented in the
//! 600 × 1000 front photo as `estimate` does without a plate) and, on a 4000 × 3000
//! JPEG, `decode_photo_4000x3000_jpeg` and `person_photo_4000x3000` (detection,
//! keypoints, the choice and the mask refined by colour at the photo's resolution;
//! decoding excluded).

use super::{Bench, summary, time};
use bodyshape_person::{PoseModels, Rgb, choose_person};

/// The 600 × 1000 photo scaled 3× (nearest) and set into a 4000 × 3000 frame of its
/// left column's colours: a 12-MP phone photo of a person ~2400 px tall.
fn twelve_megapixels(photo: &[u8], w: usize, h: usize) -> Vec<u8> {
    let (big_w, big_h) = (4000usize, 3000usize);
    let (scaled_w, left) = (3 * w, (4000 - 3 * w) / 2);
    let mut out = vec![0u8; big_w * big_h * 3];
    for y in 0..big_h {
        let sy = (y / 3).min(h - 1);
        for x in 0..big_w {
            let sx = if x < left || x >= left + scaled_w { 0 } else { (x - left) / 3 };
            let (i, j) = ((y * big_w + x) * 3, (sy * w + sx) * 3);
            out[i..i + 3].copy_from_slice(&photo[j..j + 3]);
        }
    }
    out
}

impl Bench<'_> {
    pub(crate) fn people(&self, sink: &mut f64) -> serde_json::Map<String, serde_json::Value> {
        let mut out = serde_json::Map::new();
        let n = self.n.min(10);
        out.insert(
            "pose_models_load".into(),
            summary(time(n.min(5), || {
                if PoseModels::load().is_ok() {
                    *sink += 1.0;
                }
            })),
        );
        let (front, photo) = (&self.front, self.front_photo());
        let person_box = Some(bodyshape_estimate::cameras::person_box(front));
        let lossless = bodyshape_segment::Compression::Lossless;
        let t = time(n, || {
            let found = bodyshape_estimate::people::person_in_photo(
                &photo,
                front.width,
                front.height,
                person_box,
                lossless,
                None,
            );
            if let Ok(p) = found {
                *sink += p.mask[0] as f64;
            }
        });
        out.insert("person_photo_front".into(), summary(t));
        let (w, h) = (front.width as usize, front.height as usize);
        let big = twelve_megapixels(&photo, w, h);
        let Some(jpeg) = encode_jpeg(&big, 4000, 3000) else { return out };
        let decode = time(n, || {
            if let Ok(img) = image::load_from_memory(&jpeg) {
                *sink += img.width() as f64;
            }
        });
        out.insert("decode_photo_4000x3000_jpeg".into(), summary(decode));
        let Ok(decoded) = image::load_from_memory(&jpeg).map(|i| i.to_rgb8().into_raw()) else { return out };
        let Ok(models) = bodyshape_estimate::people::pose_models() else { return out };
        let person = time(n, || {
            let Ok(people) = models.find_people(Rgb { data: &decoded, width: 4000, height: 3000 }) else { return };
            if let Ok(i) = choose_person(&people, 4000, 3000, None) {
                let photo = Rgb { data: &decoded, width: 4000, height: 3000 };
                let mask = bodyshape_person::refine::refined_mask(photo, &people[i].mask);
                *sink += mask.iter().filter(|&&p| p > 0).count() as f64;
            }
        });
        out.insert("person_photo_4000x3000".into(), summary(person));
        out
    }
}

fn encode_jpeg(rgb: &[u8], w: u32, h: u32) -> Option<Vec<u8>> {
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
        .encode(rgb, w, h, image::ExtendedColorType::Rgb8)
        .ok()?;
    Some(jpeg)
}
