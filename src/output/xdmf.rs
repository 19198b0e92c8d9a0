//! XDMF sidecars: `run.xdmf` (the automata, one grid per frame) and `run.probes.xdmf` (the
//! probes that sample a set of automata, one grid per sample), XML files that point into the
//! HDF5 datasets with hyperslabs, so that ParaView, VisIt and VTK's `vtkXdmfReader` open a run
//! without an H5MD reader. They are made from what the file holds, so they can be written
//! again for any file (`mdca xdmf run.h5`). docs/output.md, "ParaView and VTK", describes them.

use hdf5::{Dataset, File, Group};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The per-automaton time series that become point attributes, in the order of the file.
const FIELDS: [&str; 6] = [
    "position",
    "velocity",
    "angular_velocity",
    "displacement",
    "rotation",
    "stress",
];

/// mdca stores the symmetric stress as xx yy zz xy xz yz; XDMF's Tensor6 is XX XY XZ YY YZ ZZ
/// (VTK expands it to the 9 components of the full tensor, row by row).
const TENSOR6_FROM_STORED: [usize; 6] = [0, 3, 4, 1, 5, 2];

/// `run.xdmf` for `run.h5`.
pub fn sidecar_path(h5: &Path) -> PathBuf {
    h5.with_extension("xdmf")
}

/// `run.probes.xdmf` for `run.h5`.
pub fn probes_sidecar_path(h5: &Path) -> PathBuf {
    h5.with_extension("probes.xdmf")
}

/// A time series `[T, N, C]` of floats.
struct Series {
    path: String,
    dims: Vec<usize>,
    precision: usize,
}

impl Series {
    fn open(ds: &Dataset, path: String) -> hdf5::Result<Option<Series>> {
        let dims = ds.shape();
        let dtype = ds.dtype()?;
        if dims.len() != 3 || !dtype.is::<f64>() && !dtype.is::<f32>() {
            return Ok(None);
        }
        Ok(Some(Series {
            path,
            dims,
            precision: dtype.size(),
        }))
    }

    /// Row `t` of components `comps`, as one DataItem (a JOIN of single-component slabs when
    /// the components are reordered or picked).
    fn slab(&self, h5: &str, t: usize, comps: &[usize]) -> String {
        let (n, c) = (self.dims[1], self.dims[2]);
        let whole = format!(
            r#"<DataItem Dimensions="{} {n} {c}" NumberType="Float" Precision="{}" Format="HDF">{h5}:{}</DataItem>"#,
            self.dims[0], self.precision, self.path
        );
        if comps.len() == c && comps.iter().enumerate().all(|(k, &j)| k == j) {
            return format!(
                r#"<DataItem ItemType="HyperSlab" Dimensions="{n} {c}" Type="HyperSlab"><DataItem Dimensions="3 3" Format="XML">{t} 0 0 1 1 1 1 {n} {c}</DataItem>{whole}</DataItem>"#
            );
        }
        let mut items = String::new();
        for &j in comps {
            let _ = write!(
                items,
                r#"<DataItem ItemType="HyperSlab" Dimensions="{n} 1" Type="HyperSlab"><DataItem Dimensions="3 3" Format="XML">{t} 0 {j} 1 1 1 1 {n} 1</DataItem>{whole}</DataItem>"#
            );
        }
        let args: Vec<String> = (0..comps.len()).map(|k| format!("${k}")).collect();
        format!(
            r#"<DataItem ItemType="Function" Function="JOIN({})" Dimensions="{n} {}">{items}</DataItem>"#,
            args.join(", "),
            comps.len()
        )
    }
}

/// A point attribute of a grid: its name and the series it reads.
fn attribute(name: &str, s: &Series, h5: &str, t: usize) -> String {
    let c = s.dims[2];
    let (kind, comps): (&str, Vec<usize>) = match c {
        1 => ("Scalar", vec![0]),
        3 => ("Vector", vec![0, 1, 2]),
        6 if name == "stress" => ("Tensor6", TENSOR6_FROM_STORED.to_vec()),
        _ => ("Matrix", (0..c).collect()),
    };
    format!(
        r#"<Attribute Name="{name}" AttributeType="{kind}" Center="Node">{}</Attribute>"#,
        s.slab(h5, t, &comps)
    )
}

/// A static dataset as a DataItem.
fn whole(ds: &Dataset, path: &str, h5: &str) -> hdf5::Result<String> {
    let dims: Vec<String> = ds.shape().iter().map(usize::to_string).collect();
    let dtype = ds.dtype()?;
    let kind = if dtype.is::<f64>() || dtype.is::<f32>() {
        "Float"
    } else {
        "Int"
    };
    Ok(format!(
        r#"<DataItem Dimensions="{}" NumberType="{kind}" Precision="{}" Format="HDF">{h5}:{path}</DataItem>"#,
        dims.join(" "),
        dtype.size()
    ))
}

fn times(group: &Group) -> hdf5::Result<Vec<f64>> {
    group.dataset("time")?.read_raw::<f64>()
}

/// One temporal collection: a grid per time, `n` points at `geometry(t)` with the point
/// attributes `attrs` (series) and `statics` (DataItems of fixed data).
struct Collection<'a> {
    name: &'a str,
    n: usize,
    times: &'a [f64],
    geometry: &'a dyn Fn(usize) -> String,
    attrs: &'a [(String, Series)],
    statics: &'a [(String, String)],
}

impl Collection<'_> {
    fn write(&self, out: &mut String, h5: &str) {
        let (name, n) = (self.name, self.n);
        let _ = writeln!(
            out,
            r#"  <Grid Name="{name}" GridType="Collection" CollectionType="Temporal">"#
        );
        for (t, time) in self.times.iter().enumerate() {
            let _ = writeln!(
                out,
                r#"   <Grid Name="{name} {t}" GridType="Uniform"><Time Value="{time:e}"/>"#
            );
            let _ = writeln!(
                out,
                r#"    <Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>"#
            );
            let _ = writeln!(
                out,
                r#"    <Geometry GeometryType="XYZ">{}</Geometry>"#,
                (self.geometry)(t)
            );
            for (a, s) in self.attrs {
                let _ = writeln!(out, "    {}", attribute(a, s, h5, t));
            }
            for (a, item) in self.statics {
                let _ = writeln!(
                    out,
                    r#"    <Attribute Name="{a}" AttributeType="Scalar" Center="Node">{item}</Attribute>"#
                );
            }
            let _ = writeln!(out, "   </Grid>");
        }
        let _ = writeln!(out, "  </Grid>");
    }
}

fn document(body: &str) -> String {
    format!(
        "<?xml version=\"1.0\" ?>\n<!-- Written by mdca; points into the HDF5 file next to it. -->\n<Xdmf Version=\"2.0\">\n <Domain>\n{body} </Domain>\n</Xdmf>\n"
    )
}

/// The text of `run.xdmf`: `h5` is the file name the DataItems name (the HDF5 file, next to
/// the sidecar).
pub fn automata_text(file: &File, h5: &str) -> hdf5::Result<String> {
    let g = file.group("particles/automata")?;
    let n = g.dataset("initial_position")?.shape()[0];
    let mut series = Vec::new();
    let mut clock = None;
    for name in FIELDS {
        if let Ok(fg) = g.group(name)
            && let Some(s) = Series::open(
                &fg.dataset("value")?,
                format!("/particles/automata/{name}/value"),
            )?
        {
            if clock.is_none() {
                clock = Some(times(&fg)?);
            }
            series.push((name.to_string(), s));
        }
    }
    let mut times = clock.unwrap_or_default();
    // A series cut by a failed write is shorter; show the frames that every series holds.
    let frames = series
        .iter()
        .map(|(_, s)| s.dims[0])
        .min()
        .unwrap_or(0)
        .min(times.len());
    times.truncate(frames);
    let position = series
        .iter()
        .position(|(name, _)| name == "position")
        .map(|k| series.remove(k).1);
    let initial = whole(
        &g.dataset("initial_position")?,
        "/particles/automata/initial_position",
        h5,
    )?;
    let geometry = |t: usize| match &position {
        Some(p) => p.slab(h5, t, &[0, 1, 2]),
        None => initial.clone(),
    };
    let mut statics = Vec::new();
    for name in ["id", "mass"] {
        if let Ok(ds) = g.dataset(name) {
            statics.push((
                name.to_string(),
                whole(&ds, &format!("/particles/automata/{name}"), h5)?,
            ));
        }
    }
    let mut body = String::new();
    Collection {
        name: "automata",
        n,
        times: &times,
        geometry: &geometry,
        attrs: &series,
        statics: &statics,
    }
    .write(&mut body, h5);
    Ok(document(&body))
}

/// The text of `run.probes.xdmf`, or `None` when no probe samples a set of automata: one
/// temporal collection per probe with an `initial_position` and per-automaton elements, at
/// the initial positions (displacements are attributes, for ParaView's Warp By Vector).
pub fn probes_text(file: &File, h5: &str) -> hdf5::Result<Option<String>> {
    let Ok(obs) = file.group("observables") else {
        return Ok(None);
    };
    let mut body = String::new();
    for name in obs.member_names()? {
        let Ok(p) = obs.group(&name) else { continue };
        let Ok(x0) = p.dataset("initial_position") else {
            continue;
        };
        let n = x0.shape()[0];
        let mut series = Vec::new();
        let mut clock = None;
        for element in p.member_names()? {
            let Ok(eg) = p.group(&element) else { continue };
            let Ok(v) = eg.dataset("value") else { continue };
            if let Some(s) = Series::open(&v, format!("/observables/{name}/{element}/value"))?
                && s.dims[1] == n
            {
                if clock.is_none() {
                    clock = Some(times(&eg)?);
                }
                series.push((element, s));
            }
        }
        if series.is_empty() {
            continue;
        }
        let mut times = clock.unwrap_or_default();
        let samples = series.iter().map(|(_, s)| s.dims[0]).min().unwrap_or(0);
        times.truncate(samples);
        let at = whole(&x0, &format!("/observables/{name}/initial_position"), h5)?;
        let mut statics = Vec::new();
        if let Ok(ds) = p.dataset("automaton") {
            statics.push((
                "automaton".to_string(),
                whole(&ds, &format!("/observables/{name}/automaton"), h5)?,
            ));
        }
        Collection {
            name: &name,
            n,
            times: &times,
            geometry: &|_| at.clone(),
            attrs: &series,
            statics: &statics,
        }
        .write(&mut body, h5);
    }
    Ok((!body.is_empty()).then(|| document(&body)))
}

/// Write the sidecars of the HDF5 file `h5_path` (open as `file`), each through a temporary
/// file and a rename, so that a reader never sees half of one. Returns the files written.
pub fn write_sidecars(file: &File, h5_path: &Path) -> Result<Vec<PathBuf>, String> {
    let h5 = h5_path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| format!("{}: not a file name XDMF can name", h5_path.display()))?;
    if h5.contains(['<', '>', '&', '"', ':']) {
        return Err(format!(
            "{h5}: a file name with one of < > & \" : cannot be named in an XDMF file"
        ));
    }
    let why = |e: hdf5::Error| {
        format!(
            "cannot read {} for its XDMF sidecar: {e}",
            h5_path.display()
        )
    };
    let mut written = Vec::new();
    let automata = automata_text(file, h5).map_err(why)?;
    let probes = probes_text(file, h5).map_err(why)?;
    let mut put = |path: PathBuf, text: &str| -> Result<(), String> {
        let temp = path.with_extension("xdmf.partial");
        if let Err(e) = std::fs::write(&temp, text).and_then(|()| std::fs::rename(&temp, &path)) {
            let _ = std::fs::remove_file(&temp);
            return Err(format!("cannot write {}: {e}", path.display()));
        }
        written.push(path);
        Ok(())
    };
    put(sidecar_path(h5_path), &automata)?;
    let probes_path = probes_sidecar_path(h5_path);
    match probes {
        Some(text) => put(probes_path, &text)?,
        // A sidecar of an earlier run of the same name would point at series that are gone.
        None => {
            let _ = std::fs::remove_file(probes_path);
        }
    }
    Ok(written)
}

/// Write the sidecars of an HDF5 file on disk (`mdca xdmf`).
pub fn write_for(h5_path: &Path) -> Result<Vec<PathBuf>, String> {
    let file = File::open(h5_path)
        .map_err(|e| format!("cannot open {} as HDF5: {e}", h5_path.display()))?;
    if file.group("particles/automata").is_err() {
        return Err(format!(
            "{}: no /particles/automata group (not an mdca output file)",
            h5_path.display()
        ));
    }
    write_sidecars(&file, h5_path)
}
