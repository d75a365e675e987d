import ctypes, sys, re
lib = ctypes.CDLL('/tmp/polyrsa-nvrtc/nvidia/cuda_nvrtc/lib/libnvrtc.so.12')
def compile(kdir, extra):
    src = open(kdir + '/stages.cu').read().encode()
    prog = ctypes.c_void_p()
    assert lib.nvrtcCreateProgram(ctypes.byref(prog), src, b'stages.cu', 0, None, None) == 0
    opts = [b'--gpu-architecture=sm_90', b'--fmad=false', ('-I' + kdir).encode(), b'--ptxas-options=-v'] + [e.encode() for e in extra]
    arr = (ctypes.c_char_p * len(opts))(*opts)
    rc = lib.nvrtcCompileProgram(prog, len(opts), arr)
    n = ctypes.c_size_t(); lib.nvrtcGetProgramLogSize(prog, ctypes.byref(n))
    buf = ctypes.create_string_buffer(n.value); lib.nvrtcGetProgramLog(prog, buf)
    return rc, buf.value.decode(errors='replace')
rc, log = compile(sys.argv[1], sys.argv[2:])
print('rc', rc)
name = None
for line in log.splitlines():
    m = re.search(r"Compiling entry function '(\w+)'", line)
    if m: name = m.group(1); continue
    m = re.search(r'Function properties for (\w+)', line)
    if m: name = m.group(1); continue
    if 'bytes stack frame' in line or 'Used' in line:
        print(name, line.strip().replace('ptxas info    : ', ''))
if rc: print(log[:3000])
