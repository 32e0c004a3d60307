"""Thermal models (§2.3.2, §2.4.2): lumped networks with latent heat, the MMA/TMS/stage network."""

from nanopos.thermal.network import (NODES, PhaseChange, ThermalNetwork, encoder_expansion, mma_network,
                                     tms_run)

__all__ = ["NODES", "PhaseChange", "ThermalNetwork", "encoder_expansion", "mma_network", "tms_run"]
