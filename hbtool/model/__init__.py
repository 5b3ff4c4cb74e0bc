"""Physical model descriptions: driveline, clutch damper, gear backlash, engine, drag, vehicle."""
