//! Job runner for ekonte: pose estimation, motion generation, import, rendering, mail.
