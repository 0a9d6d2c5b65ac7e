"""Studies on the cores: characterisation, the compensator sweep, the RTHS campaign, main job."""
