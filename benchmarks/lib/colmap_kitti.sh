# Shared by the KITTI benchmarks: COLMAP 3.8's own SIFT extraction (CPU, headless) of the images linked in a
# directory, with the PINHOLE camera of a geoloc cameras.txt. Usage: colmap_extract DB IMAGE_DIR CAMERAS_TXT LOG
colmap_extract() {
  local cam
  cam=$(grep -v '^#' "$3" | head -1 | awk '{print $5","$6","$7","$8}')
  QT_QPA_PLATFORM=offscreen colmap feature_extractor --database_path "$1" --image_path "$2" --ImageReader.camera_model PINHOLE \
    --ImageReader.single_camera 1 --ImageReader.camera_params "$cam" --SiftExtraction.use_gpu 0 >> "$4" 2>&1
}
