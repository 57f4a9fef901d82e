<?xml version="1.0" encoding="UTF-8" ?>
<!-- Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
     Fast DDS participant profile used by the tests and `forest demo`: more, faster initial
     discovery announcements (20 at 100 ms instead of 5 at 100 ms), which removes the
     occasional 3 s discovery stall between processes that start at the same time. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="forest_fast_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
