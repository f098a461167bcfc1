//! Files in and out: bounded reads that name the file, meshes by extension, and
//! output folders written atomically (a temporary sibling renamed into place).

use anyhow::{Context, Result, bail};
use bodyshape_geometry::{atomic::write_atomic, obj};
use std::path::Path;

/// Mesh file formats the CLI writes.
enum MeshFormat {
    Obj,
    Ply,
}

/// Checks that an output mesh path ends in a supported extension.
pub fn mesh_format_checked(path: &Path) -> Result<()> {
    mesh_format(path).map(|_| ())
}

/// The format of an output mesh path, from its extension.
fn mesh_format(path: &Path) -> Result<MeshFormat> {
    match path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase().as_str() {
        "obj" => Ok(MeshFormat::Obj),
        "ply" => Ok(MeshFormat::Ply),
        _ => bail!("{}: output mesh must end in .obj or .ply", path.display()),
    }
}

/// Writes a mesh as OBJ or PLY (by extension), atomically.
pub fn write_mesh(path: &Path, mesh: &bodyshape_geometry::Mesh) -> Result<()> {
    let bytes = match mesh_format(path)? {
        MeshFormat::Obj => obj::to_string(mesh).into_bytes(),
        MeshFormat::Ply => bodyshape_geometry::ply::to_bytes(mesh),
    };
    write_atomic(path, &bytes).with_context(|| format!("writing {}", path.display()))
}

/// Largest mesh or scan file read (bytes); documented in the README's "What it refuses".
pub const MAX_MESH_FILE_BYTES: u64 = 1 << 30;
/// Largest JSON file read (cameras, markers, example lists, results).
pub const MAX_JSON_FILE_BYTES: u64 = 64 << 20;

/// The bytes of `path`, refused (naming the file) when it is larger than `max`,
/// before anything is read.
pub fn read_bounded(path: &Path, max: u64) -> Result<Vec<u8>> {
    let size = std::fs::metadata(path).with_context(|| format!("cannot read {}", path.display()))?.len();
    if size > max {
        bail!("{}: {size} bytes, over the limit of {max} for this kind of file", path.display());
    }
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

/// The text of a JSON file at `path` (at most [`MAX_JSON_FILE_BYTES`]).
pub fn read_json_text(path: &Path) -> Result<String> {
    let bytes = read_bounded(path, MAX_JSON_FILE_BYTES)?;
    String::from_utf8(bytes).map_err(|_| anyhow::anyhow!("{}: not UTF-8 text", path.display()))
}

/// Reads an OBJ mesh with errors that name the file.
pub fn read_mesh(path: &Path) -> Result<bodyshape_geometry::Mesh> {
    let bytes = read_bounded(path, MAX_MESH_FILE_BYTES)?;
    obj::parse_bytes(&bytes).with_context(|| format!("{} is not a usable triangle mesh", path.display()))
}

/// The output folder: a previous estimate (holds `result.json`) is replaced; any
/// other existing path needs `--overwrite`.
pub fn check_out(out: &Path, overwrite: bool) -> Result<()> {
    if out.exists() {
        if !out.is_dir() {
            bail!("--out {}: exists and is not a folder", out.display());
        }
        let previous = out.join("result.json").is_file();
        let empty = std::fs::read_dir(out).map(|mut d| d.next().is_none()).unwrap_or(false);
        if !previous && !empty && !overwrite {
            bail!(
                "--out {}: the folder exists and is not from a previous estimate; pass --overwrite to replace it",
                out.display()
            );
        }
    }
    Ok(())
}

/// Writes `files` (name, bytes) as folder `out`: into a temporary sibling, then
/// renamed into place, so `out` is either the old folder or the complete new one.
pub fn write_folder(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let parent = out.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let stem = out.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "estimate".into());
    let tmp = parent.join(format!(".{stem}.tmp-{}", std::process::id()));
    let old = parent.join(format!(".{stem}.old-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let _pending = bodyshape_geometry::atomic::pending_remove(&tmp);
    std::fs::create_dir(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let result = (|| -> Result<()> {
        for (name, bytes) in files {
            std::fs::write(tmp.join(name), bytes).with_context(|| format!("writing {name}"))?;
        }
        let _restore = bodyshape_geometry::atomic::pending_restore(&old, out);
        if out.exists() {
            std::fs::rename(out, &old).with_context(|| format!("moving the old {} aside", out.display()))?;
        }
        std::fs::rename(&tmp, out).with_context(|| format!("renaming into {}", out.display()))?;
        bodyshape_geometry::atomic::note_committed(out);
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
        if old.exists() && !out.exists() {
            let _ = std::fs::rename(&old, out);
        }
    }
    result
}
