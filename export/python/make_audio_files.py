"""Small audio files for the decoder tests: a 0.5 s 440 Hz tone in every format and sample
type the runtime reads, and broken files.

    python export/python/make_audio_files.py   # writes tests/data/audio-files/
"""
import numpy as np, soundfile as sf, os, io
out = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'tests', 'data', 'audio-files')
os.makedirs(out, exist_ok=True)
def tone(sr, secs=0.5, ch=1):
    t = np.arange(int(sr*secs))/sr
    y = 0.5*np.sin(2*np.pi*440*t)
    return np.stack([y, 0.5*y], 1) if ch == 2 else y
sf.write(f'{out}/tone-16k-pcm16.wav', tone(16000), 16000, subtype='PCM_16')
sf.write(f'{out}/tone-11k-pcm8.wav', tone(11025), 11025, subtype='PCM_U8')
sf.write(f'{out}/tone-48k-pcm24-stereo.wav', tone(48000, ch=2), 48000, subtype='PCM_24')
sf.write(f'{out}/tone-22k-pcm32.wav', tone(22050), 22050, subtype='PCM_32')
sf.write(f'{out}/tone-44k-float.wav', tone(44100), 44100, subtype='FLOAT')
sf.write(f'{out}/tone-44k.flac', tone(44100), 44100, subtype='PCM_16')
sf.write(f'{out}/tone-44k.ogg', tone(44100, ch=2), 44100, format='OGG', subtype='VORBIS')
sf.write(f'{out}/tone-44k.mp3', tone(44100), 44100, format='MP3', subtype='MPEG_LAYER_III')
sf.write(f'{out}/empty.wav', np.zeros(0), 16000, subtype='PCM_16')
y = tone(16000).astype(np.float32); y[100] = np.nan
sf.write(f'{out}/nan-float.wav', y, 16000, subtype='FLOAT')
sf.write(f'{out}/silence-16k.wav', np.zeros(8000), 16000, subtype='PCM_16')
good = open(f'{out}/tone-16k-pcm16.wav','rb').read()
open(f'{out}/truncated.wav','wb').write(good[:200])
flac = open(f'{out}/tone-44k.flac','rb').read()
open(f'{out}/corrupt.flac','wb').write(flac[:200] + bytes((b*7+3) % 256 for b in flac[200:]))
open(f'{out}/truncated-header.wav','wb').write(good[:30])
sf.write(f'{out}/tone.aiff', tone(16000), 16000, format='AIFF', subtype='PCM_16')
for f in sorted(os.listdir(out)): print(f, os.path.getsize(f'{out}/{f}'))
# a click track for the decoders' sample counts and timing: 0.5 s at 44.1 kHz, clicks at samples
# 4410 and 13230 over a faint tone; encoded by LAME (its Xing/LAME tag holds delay and
# padding), oggenc (Vorbis: the last granule position ends the stream) and ffmpeg (MS-ADPCM)
import subprocess
y = np.zeros(22050)
for c in (4410, 13230):
    y[c:c + 8] = [0.9, -0.9, 0.6, -0.6, 0.3, -0.3, 0.1, -0.1]
y += 0.05 * np.sin(2 * np.pi * 440 * np.arange(22050) / 44100)
sf.write(f'{out}/click.wav', y, 44100, subtype='PCM_16')
subprocess.run(['lame', '--quiet', '-b', '128', f'{out}/click.wav', f'{out}/click-lame.mp3'], check=True)
subprocess.run(['oggenc', '-Q', f'{out}/click.wav', '-o', f'{out}/click.ogg'], check=True)
subprocess.run(['ffmpeg', '-v', 'error', '-y', '-i', f'{out}/click.wav', '-c:a', 'adpcm_ms', f'{out}/click-adpcm.wav'], check=True)
import librosa
for f in ('click.wav', 'click-lame.mp3', 'click.ogg', 'click-adpcm.wav'):
    z, _ = librosa.load(f'{out}/{f}', sr=None)
    print(f, 'librosa:', len(z), 'samples, first click at', int(np.argmax(np.abs(z[:8000]))))
