"""The report's criteria: key, label, unit, comparison, threshold setting, and what each one
measures and why (the table behind ``report.md`` and ``docs/report-metrics.md``).

Adding a metric: its measurement goes into :mod:`cad2pfc.report.metrics`, its row here, its value
into :func:`cad2pfc.report.assess.make_report`. ``op`` is ``"<="`` (the value must not exceed the
threshold) or ``">="``; ``setting`` names the attribute of ``Settings.report`` that holds it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class MetricDoc:
    key: str  # criterion key in report.json
    label: str
    unit: str
    op: str  # "<=" (value must not exceed) or ">="
    setting: str  # attribute of Settings.report holding the threshold
    what: str
    formula: str
    why: str


CRITERIA: tuple[MetricDoc, ...] = (
    MetricDoc(
        "porosity_error",
        "global porosity error",
        "-",
        "<=",
        "porosity_error",
        "Achieved area porosity of the drawn model area against the target.",
        "n = 1 - Σ_b area(disc_b ∩ model) / S (exact disc clipping); |n - n_target|",
        "Generators are judged within ~2 % of the requested porosity; the plan (eq. 2) "
        "puts the exact solid area in, so a larger error means the walls moved (δ) or "
        "balls were lost.",
    ),
    MetricDoc(
        "zone_porosity_error",
        "worst region/zone porosity error",
        "-",
        "<=",
        "zone_porosity_error",
        "Porosity of every delivery region and material zone (inside the model).",
        "max over regions and zones of |n_k - n_target|",
        "Small areas near walls are looser (wall effect), so twice the global limit.",
    ),
    MetricDoc(
        "homogeneity_cov",
        "local porosity CoV",
        "-",
        "<=",
        "homogeneity_cov",
        "Spread of porosity in measurement circles on a regular grid (circles cut by a "
        "wall are excluded).",
        "CoV = std(n_c) / mean(n_c), n_c = 1 - Σ lens(circle, disc_b)/(π R_c²), "
        "R_c = circle_radius × R_max, grid spacing R_c",
        "The sample packings measure CoV 0.07-0.09 in circles of 4 R_max; 0.15 flags "
        "segregation, arching or voids.",
    ),
    MetricDoc(
        "wall_stress_error",
        "worst wall stress error",
        "-",
        "<=",
        "wall_stress_error",
        "Final stress on every wall against the required servo stress.",
        "max_w |σ_w - σ_req| / σ_req, σ_w = |F_w| / D_w (eq. 7)",
        "Twice the servo tolerance (0.05): walls with few contacts fluctuate.",
    ),
    MetricDoc(
        "mean_stress_error",
        "assembly mean stress error",
        "-",
        "<=",
        "mean_stress_error",
        "Mean stress of the assembly from the contact forces (Love-Weber) vs the required.",
        "σ_ij = (1/S) Σ_c f_i l_j; p = (σ1 + σ2)/2; |p - σ_req| / σ_req",
        "'Low stress state': the interior should carry about the boundary stress, not a "
        "multiple of it (locked-in expansion stress).",
    ),
    MetricDoc(
        "deviator_ratio",
        "assembly deviator / required",
        "-",
        "<=",
        "deviator_stress",
        "Deviatoric part of the assembly's mean stress tensor.",
        "q = (σ1 - σ2)/2; q / σ_req",
        "An isotropically servoed packing should be nearly isotropic in stress.",
    ),
    MetricDoc(
        "overlap_mean",
        "mean overlap",
        "x R",
        "<=",
        "mean_overlap",
        "Mean overlap of the active contacts as a fraction of the smaller radius.",
        "mean_c U_c / min(r_i, r_j)",
        "Soft-contact DEM after relaxation: ≲ 1 % of R; larger means stored energy.",
    ),
    MetricDoc(
        "overlap_max",
        "largest overlap",
        "x R",
        "<=",
        "max_overlap",
        "Largest overlap as a fraction of the smaller radius.",
        "max_c U_c / min(r_i, r_j)",
        "5 % of R marks a locally jammed, over-compressed contact.",
    ),
    MetricDoc(
        "floater_fraction",
        "floater fraction",
        "-",
        "<=",
        "floater_fraction",
        "Fraction of balls with fewer than 2 active contacts (walls count).",
        "N(c_b < 2) / N",
        "Random 2D packings hold some rattlers (the samples measure 10-12 %); more than "
        "15 % means the assembly is not jammed.",
    ),
    MetricDoc(
        "coordination",
        "coordination without floaters",
        "-",
        ">=",
        "coordination_min",
        "Mean number of contacts per ball, over the non-floating balls.",
        "Z = Σ_{b: c_b ≥ 2} c_b / N(c_b ≥ 2)",
        "Frictional 2D packings are stable from Z ≈ 3 (isostatic limit).",
    ),
    MetricDoc(
        "fabric_anisotropy",
        "fabric anisotropy",
        "-",
        "<=",
        "fabric_anisotropy",
        "Fabric tensor of the ball-ball contact normals.",
        "φ_ij = <n_i n_j>, eigenvalues φ1 ≥ φ2 (isotropic: 0.5, 0.5); a = 2 (φ1 - φ2)",
        "Expansion under an isotropic servo should not build a preferred direction.",
    ),
    MetricDoc(
        "unbalanced_ratio",
        "mean unbalanced-force ratio",
        "-",
        "<=",
        "unbalanced_ratio",
        "Static equilibrium at the end of the script.",
        "mean_b |F_unbal,b| / mean_b |F_contact,b| (PFC's ratio)",
        "PFC practice counts 1e-3-1e-4 as equilibrium; 1e-2 is a generous ceiling.",
    ),
    MetricDoc(
        "delta",
        "boundary area change δ",
        "%",
        "<=",
        "delta",
        "Area change between the servoed boundary and the drawing (eq. 17).",
        "Δl_i = ±|Δx_i| (eq. 14, + outward), ΔS = Σ Δl_i D_i (eq. 15), δ = |ΔS/S| 100 %",
        "The paper tunes λ so that δ → 0; a few percent is a well-chosen schedule.",
    ),
    MetricDoc(
        "release_escapes",
        "balls escaping on release",
        "balls",
        "<=",
        "release_escapes",
        "Balls whose centre is outside the drawn boundary after the walls (and bonds) are "
        "removed and the assembly cycled without gravity.",
        "count_b [x_b ∉ model] after release_cycles steps",
        "The paper's 'no overflow' claim: zero.",
    ),
)
