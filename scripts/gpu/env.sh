# Sourced by the scripts/gpu/*.sh steps on the GPU machine. W is the work folder that holds
# bin/ (ras + test binaries), src/ (the models' own sources), m/ (exports), ort/ (onnxruntime-gpu's
# libraries), log/ and out/.
export W=${W:-/root/w}
export PYTHONUNBUFFERED=1
export PYTHONPATH=$W/site${PYTHONPATH:+:$PYTHONPATH}
# CUDA 13 / cuDNN 9 from the image's pip packages (onnxruntime-gpu 1.32 links libcublas.so.13,
# libcudart.so.13, libcudnn.so.9, libcufft.so.12, libcurand.so.10).
SP=$(python3 -c 'import site; print(site.getsitepackages()[0])')
NV=$(find "$SP/nvidia" -name 'lib*.so*' -printf '%h\n' 2>/dev/null | sort -u | paste -sd:)
export LD_LIBRARY_PATH=$W/ort:$NV:/usr/local/cuda/lib64${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
export ORT_DYLIB_PATH=$W/ort/libonnxruntime.so.1.32.0
# wgpu (the renderer) on the NVIDIA Vulkan driver, through the carried loader.
export VK_DRIVER_FILES=/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json
export __EGL_VENDOR_LIBRARY_FILENAMES=/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json
export RAS=$W/bin/ras
