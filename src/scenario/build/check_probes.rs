//! `[[probe]]`: the probe requests (parsed in scenario::extensions) and their count.

use super::{ScenarioError, extensions};
use crate::probes::{self, ProbeRequest};
use crate::rotation::RotationMode;

pub(super) fn probes(
    list: &[extensions::ProbeSpec],
    dt: f64,
    mode: RotationMode,
    mdanalysis_compat: bool,
) -> Result<Vec<ProbeRequest>, ScenarioError> {
    let probes = extensions::probes(list, dt, mode, mdanalysis_compat)?;
    probes::check_request_counts(&probes)?;
    Ok(probes)
}

#[cfg(test)]
mod tests {
    use super::super::tests::error_with;

    #[test]
    fn too_many_line_points_name_the_key() {
        let e = error_with("quick_probes.toml", &["probe[3].n=20000000"]);
        assert_eq!(
            e.to_string(),
            "`probe[3].n`: 20000000 points is more than a probe may have (10000000)"
        );
    }
}
