"""Wires TTS, vocoder and gesture stages into the product (Synthesizer, outputs, batch)."""
