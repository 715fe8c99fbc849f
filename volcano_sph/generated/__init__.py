"""Code generated from the stage table (volcano_sph/stages.py) by volcano_sph.codegen."""
