"""The validation studies and reports that drive the engine; the engine never imports them."""
