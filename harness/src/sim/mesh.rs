//! Collision meshes of a robot description: where a URDF's `<mesh filename>` points, reading
//! the file (STL binary or ASCII, OBJ, Collada through `mesh-loader`), and the convex shapes the
//! simulator collides with it.
//!
//! A mesh is read in the file's units times the URDF's `scale` (Collada's `<unit meter>` is
//! applied by the loader) and must come out in metres, as URDF requires.

use parry3d::shape::SharedShape;
use parry3d::transformation::vhacd::{VHACDParameters, VHACD};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// How a mesh collider becomes shapes the simulator collides.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeshColliders {
    /// One convex hull per mesh: fast, and conservative (fills concavities).
    #[default]
    ConvexHull,
    /// Convex parts from parry's VHACD, computed once per mesh content and cached on disk.
    ConvexDecomposition,
    /// The triangle mesh itself: exact surface, slowest distance queries.
    Trimesh,
}

/// Where to look for meshes and where to keep decompositions.
#[derive(Debug, Clone, Default)]
pub struct MeshOptions {
    /// Folders searched for `package://PKG/rest` (as `PKG/rest`, or `rest` in a folder named
    /// `PKG`); empty means the URDF's own folder and its parents.
    pub package_paths: Vec<PathBuf>,
    /// Collider shape choice.
    pub colliders: MeshColliders,
    /// Folder of cached convex decompositions; `None`: `HARNESS_CACHE_DIR`, else
    /// `$XDG_CACHE_HOME/harness`, else `$HOME/.cache/harness`.
    pub cache_dir: Option<PathBuf>,
}

/// A mesh in metres: vertices and triangles.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// Vertices (m, mesh frame).
    pub vertices: Vec<[f32; 3]>,
    /// Triangles as vertex indices.
    pub triangles: Vec<[u32; 3]>,
}

/// Smallest volume (m³) of a collision mesh's convex hull: 1 mm³. Below it the mesh is a
/// sheet, a line or a point, which cannot be a link's collision geometry.
const MIN_VOLUME_M3: f64 = 1e-9;

/// Largest bounding radius (m) of one collision mesh: no arm's link is 10 m across, but a
/// mesh written in millimetres and read as metres is.
const MAX_RADIUS_M: f64 = 5.0;

/// The file `uri` of a `<mesh filename>` in the URDF at `urdf` names, or where it was sought.
pub fn resolve(uri: &str, urdf: &Path, opt: &MeshOptions) -> Result<PathBuf, String> {
    let urdf_dir = urdf.parent().unwrap_or(Path::new("."));
    if let Some(rest) = uri.strip_prefix("package://") {
        let (pkg, rel) = rest
            .split_once('/')
            .ok_or_else(|| format!("mesh {uri:?}: expected package://PACKAGE/PATH"))?;
        let mut folders: Vec<PathBuf> = if opt.package_paths.is_empty() {
            urdf_dir.ancestors().map(Path::to_path_buf).collect()
        } else {
            opt.package_paths.clone()
        };
        if let Some(ros) = std::env::var_os("ROS_PACKAGE_PATH") {
            folders.extend(std::env::split_paths(&ros));
        }
        let (mut tried, mut packages) = (Vec::<PathBuf>::new(), Vec::<PathBuf>::new());
        for f in &folders {
            let mut roots = vec![f.join(pkg)];
            if f.file_name().is_some_and(|n| n == pkg) {
                roots.push(f.clone());
            }
            for root in roots {
                let c = root.join(rel);
                if c.is_file() {
                    return Ok(c);
                }
                if root.is_dir() && !packages.contains(&root) {
                    packages.push(root);
                }
                if !tried.contains(&c) {
                    tried.push(c);
                }
            }
        }
        let list = |v: &[PathBuf]| {
            v.iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        };
        if !packages.is_empty() {
            return Err(format!(
                "mesh {uri:?}: no file {rel:?} in package {pkg:?} (found at {})",
                list(&packages)
            ));
        }
        return Err(format!(
            "mesh {uri:?}: package {pkg:?} not found (looked for {}; set robot.package_paths \
             or ROS_PACKAGE_PATH)",
            list(&tried)
        ));
    }
    let path = Path::new(uri.strip_prefix("file://").unwrap_or(uri));
    let path = if path.is_absolute() {
        path.to_path_buf()
    } else {
        urdf_dir.join(path)
    };
    if path.is_file() {
        Ok(path)
    } else {
        Err(format!(
            "mesh {uri:?}: no such file {} (paths are relative to the URDF's folder)",
            path.display()
        ))
    }
}

/// Reads the mesh file at `path` scaled by `scale`: every part merged, in metres.
pub fn read(path: &Path, scale: [f64; 3]) -> Result<Mesh, String> {
    let mut bytes =
        std::fs::read(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    mark_binary_stl(&mut bytes);
    let scene = mesh_loader::Loader::default()
        .merge_meshes(true)
        .load_from_slice(&bytes, path)
        .map_err(|e| {
            format!(
                "{}: not a readable STL, OBJ or Collada mesh: {e}",
                path.display()
            )
        })?;
    let mut mesh = Mesh::default();
    for m in scene.meshes {
        let base = mesh.vertices.len() as u32;
        mesh.vertices.extend(m.vertices.iter().map(|v| {
            [
                (f64::from(v[0]) * scale[0]) as f32,
                (f64::from(v[1]) * scale[1]) as f32,
                (f64::from(v[2]) * scale[2]) as f32,
            ]
        }));
        mesh.triangles.extend(
            m.faces
                .iter()
                .map(|f| [f[0] + base, f[1] + base, f[2] + base]),
        );
    }
    if mesh.triangles.is_empty() {
        return Err(format!("{}: the mesh has no triangles", path.display()));
    }
    if let Some(v) = mesh
        .vertices
        .iter()
        .find(|v| v.iter().any(|c| !c.is_finite()))
    {
        return Err(format!("{}: a vertex is not finite: {v:?}", path.display()));
    }
    let n = mesh.vertices.len() as u32;
    if mesh.triangles.iter().flatten().any(|&i| i >= n) {
        return Err(format!(
            "{}: a triangle names a missing vertex",
            path.display()
        ));
    }
    Ok(mesh)
}

/// A binary STL's 80-byte header may begin with "solid", as an ASCII STL does (CAD exporters
/// write it so), and the loader then reads it as ASCII and fails. A file whose length is
/// exactly that of a binary STL with the triangle count its header gives is binary: its header,
/// which means nothing to the loader, is blanked.
fn mark_binary_stl(bytes: &mut [u8]) {
    let Some(count) = bytes.get(80..84) else {
        return;
    };
    let n = u32::from_le_bytes([count[0], count[1], count[2], count[3]]) as usize;
    let binary = n.checked_mul(50).and_then(|b| b.checked_add(84)) == Some(bytes.len());
    if binary && bytes[..80].trim_ascii_start().starts_with(b"solid") {
        bytes[..80].fill(b'_');
    }
}

/// The convex hull of `points`, refused (with `what` named) when it has no volume.
fn hull(points: &[parry3d::math::Vector], what: &str) -> Result<SharedShape, String> {
    let shape = SharedShape::convex_hull(points)
        .ok_or_else(|| format!("{what}: the mesh is flat or degenerate (no convex hull)"))?;
    let volume = f64::from(shape.mass_properties(1.0).mass());
    let radius = f64::from(shape.compute_local_bounding_sphere().radius());
    if radius > MAX_RADIUS_M {
        return Err(format!(
            "{what}: the mesh spans {radius:.1} m from its centre, expected a link of at most \
             {MAX_RADIUS_M} m (is it in millimetres? set the URDF's scale to 0.001)"
        ));
    }
    if volume < MIN_VOLUME_M3 {
        return Err(format!(
            "{what}: the mesh encloses {volume:.3e} m³, expected a solid of at least \
             {MIN_VOLUME_M3:e} m³ (is it in metres? set the URDF's scale)"
        ));
    }
    Ok(shape)
}

/// The shapes the simulator collides for `mesh` (read from `path`, named in errors), by
/// `opt.colliders`: one hull, a triangle mesh, or the convex parts of a decomposition.
pub fn colliders(mesh: &Mesh, path: &Path, opt: &MeshOptions) -> Result<Vec<SharedShape>, String> {
    let what = path.display().to_string();
    let points: Vec<parry3d::math::Vector> = mesh
        .vertices
        .iter()
        .map(|v| parry3d::math::Vector::new(v[0], v[1], v[2]))
        .collect();
    // Every choice first proves the mesh is a solid, so a sheet is refused the same way.
    let hull = hull(&points, &what)?;
    match opt.colliders {
        MeshColliders::ConvexHull => Ok(vec![hull]),
        MeshColliders::Trimesh => SharedShape::trimesh(points, mesh.triangles.clone())
            .map(|s| vec![s])
            .map_err(|e| format!("{what}: not a usable triangle mesh: {e:?}")),
        MeshColliders::ConvexDecomposition => {
            let parts = decomposition(mesh, &points, opt)?;
            parts
                .iter()
                .map(|p| {
                    let pts: Vec<_> = p
                        .iter()
                        .map(|v| parry3d::math::Vector::new(v[0], v[1], v[2]))
                        .collect();
                    self::hull(&pts, &what)
                })
                .collect()
        }
    }
}

/// The VHACD parameters of every decomposition (part of the cache key).
fn vhacd_parameters() -> VHACDParameters {
    VHACDParameters::default()
}

/// The convex parts (vertex lists, m) of `mesh`, from the cache when this content was
/// decomposed before; a part with no volume is dropped.
fn decomposition(
    mesh: &Mesh,
    points: &[parry3d::math::Vector],
    opt: &MeshOptions,
) -> Result<Vec<Vec<[f32; 3]>>, String> {
    let params = vhacd_parameters();
    let mut key = Vec::with_capacity(mesh.vertices.len() * 12 + mesh.triangles.len() * 12);
    for v in &mesh.vertices {
        for c in v {
            key.extend_from_slice(&c.to_le_bytes());
        }
    }
    for t in &mesh.triangles {
        for i in t {
            key.extend_from_slice(&i.to_le_bytes());
        }
    }
    key.extend_from_slice(format!("{params:?}").as_bytes());
    let hash = xxhash_rust::xxh3::xxh3_128(&key);
    let file = cache_dir(opt).map(|d| d.join(format!("vhacd-{hash:032x}.json")));
    if let Some(parts) = file
        .as_ref()
        .and_then(|f| std::fs::read(f).ok())
        .and_then(|b| serde_json::from_slice::<Vec<Vec<[f32; 3]>>>(&b).ok())
    {
        return Ok(parts);
    }
    let decomp = VHACD::decompose(&params, points, &mesh.triangles, true);
    let parts: Vec<Vec<[f32; 3]>> = decomp
        .compute_exact_convex_hulls(points, &mesh.triangles)
        .into_iter()
        .filter(|(v, _)| {
            SharedShape::convex_hull(v)
                .is_some_and(|s| f64::from(s.mass_properties(1.0).mass()) >= MIN_VOLUME_M3)
        })
        .map(|(v, _)| v.iter().map(|p| [p.x, p.y, p.z]).collect())
        .collect();
    if parts.is_empty() {
        return Err("the convex decomposition has no solid part".into());
    }
    // A cache that cannot be written costs time on the next load, never a result.
    if let Some(f) = file {
        let _ = write_cache(&f, &parts);
    }
    Ok(parts)
}

fn cache_dir(opt: &MeshOptions) -> Option<PathBuf> {
    if let Some(d) = &opt.cache_dir {
        return Some(d.clone());
    }
    if let Some(d) = std::env::var_os("HARNESS_CACHE_DIR") {
        return Some(PathBuf::from(d));
    }
    if let Some(d) = std::env::var_os("XDG_CACHE_HOME") {
        return Some(PathBuf::from(d).join("harness"));
    }
    std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache").join("harness"))
}

fn write_cache(file: &Path, parts: &[Vec<[f32; 3]>]) -> std::io::Result<()> {
    let dir = file.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
    serde_json::to_writer(&mut tmp, parts)?;
    tmp.persist(file).map_err(|e| e.error)?;
    Ok(())
}

/// The number of cached decompositions in `opt`'s cache folder (for tests and `validate`).
pub fn cached_decompositions(opt: &MeshOptions) -> usize {
    cache_dir(opt)
        .and_then(|d| std::fs::read_dir(d).ok())
        .map_or(0, |r| {
            r.filter_map(Result::ok)
                .filter(|e| e.file_name().to_string_lossy().starts_with("vhacd-"))
                .count()
        })
}
