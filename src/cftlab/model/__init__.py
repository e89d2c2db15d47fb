"""Model parts, by layer: leaders -> observer -> local control -> actuator -> robots (plant)."""
