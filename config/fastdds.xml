<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS transports for this cell (FASTRTPS_DEFAULT_PROFILES_FILE, set by env.sh).
     A 640x480 rgb8 frame is 921,600 bytes, larger than Fast DDS's default 512 KiB shared-memory
     segment, so by default images fall back to fragmented UDP, and a best-effort (sensor-data
     QoS) subscriber then loses most frames. A 16 MiB segment carries them whole; UDP stays on
     the loopback interface only, for discovery and anything SHM cannot carry. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large_frames</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="rearrange_cell" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large_frames</transport_id>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
