"""tts/text"""
