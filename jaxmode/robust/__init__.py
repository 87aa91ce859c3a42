"""Layer 1, robust control: loop-shaping weights (``_weights``), McFarlane–Glover LSDP
synthesis (``_lsdp``), the ν-gap (``_nugap``) and the stability margin b(P, K) (``_margin``),
uncertain parameters and systems (``_uncertain``), perturbed-plant sets (``_perturb``), the
structured singular value (``_mu``) and robust-stability analysis (``_robstab``).

May import: :mod:`jaxmode.lti` only.
"""
