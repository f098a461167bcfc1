//! Binary glTF 2.0 (`.glb`) writer: one mesh, positions (f32, m, glTF's y-up
//! right-handed frame — the world frame) and triangle indices (u32), so any glTF
//! viewer or browser shows the body.

use crate::mesh::Mesh;

/// Pads `bytes` to a multiple of 4 with `fill`.
fn pad4(bytes: &mut Vec<u8>, fill: u8) {
    while !bytes.len().is_multiple_of(4) {
        bytes.push(fill);
    }
}

/// The mesh as a `.glb` file.
pub fn to_bytes(mesh: &Mesh) -> Vec<u8> {
    let (v, t) = (mesh.vertices.len(), mesh.triangles.len());
    let mut bin = Vec::with_capacity(12 * (v + t));
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in &mesh.vertices {
        for c in 0..3 {
            bin.extend_from_slice(&p[c].to_le_bytes());
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    if v == 0 {
        (lo, hi) = ([0.0; 3], [0.0; 3]);
    }
    let positions = bin.len();
    for tri in &mesh.triangles {
        for &i in tri {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let indices = bin.len() - positions;
    let json = format!(
        concat!(
            r#"{{"asset":{{"version":"2.0","generator":"bodyshape"}},"scene":0,"scenes":[{{"nodes":[0]}}],"#,
            r#""nodes":[{{"mesh":0,"name":"body"}}],"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1,"mode":4}}]}}],"#,
            r#""accessors":[{{"bufferView":0,"componentType":5126,"count":{v},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}},"#,
            r#"{{"bufferView":1,"componentType":5125,"count":{n},"type":"SCALAR"}}],"#,
            r#""bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pl},"target":34962}},{{"buffer":0,"byteOffset":{pl},"byteLength":{il},"target":34963}}],"#,
            r#""buffers":[{{"byteLength":{bl}}}]}}"#
        ),
        lo[0],
        lo[1],
        lo[2],
        hi[0],
        hi[1],
        hi[2],
        v = v,
        n = 3 * t,
        pl = positions,
        il = indices,
        bl = bin.len()
    );
    let mut json = json.into_bytes();
    pad4(&mut json, b' ');
    pad4(&mut bin, 0);
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glb_has_the_layout_of_the_gltf_spec() {
        let m = Mesh::new(vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]], vec![[0, 1, 2]]).expect("mesh");
        let b = to_bytes(&m);
        let u32_at = |i: usize| u32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]) as usize;
        assert_eq!(&b[0..4], b"glTF");
        assert_eq!(u32_at(4), 2);
        assert_eq!(u32_at(8), b.len());
        let json_len = u32_at(12);
        assert_eq!(&b[16..20], b"JSON");
        assert_eq!(json_len % 4, 0);
        let json = std::str::from_utf8(&b[20..20 + json_len]).expect("utf8");
        assert!(json.contains(r#""count":3,"type":"VEC3","min":[0,0,0],"max":[1,2,0]"#), "{json}");
        let bin_at = 20 + json_len;
        assert_eq!(&b[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(u32_at(bin_at), 3 * 12 + 3 * 4);
        // The second vertex's x, then the indices 0, 1, 2.
        let data = bin_at + 8;
        assert_eq!(f32::from_le_bytes([b[data + 12], b[data + 13], b[data + 14], b[data + 15]]), 1.0);
        assert_eq!(u32_at(data + 36), 0);
        assert_eq!(u32_at(data + 40), 1);
        assert_eq!(u32_at(data + 44), 2);
    }
}
