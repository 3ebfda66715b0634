<?xml version="1.0"?>
<!-- ORVS MAVLink v2 dialect. Generated to C headers and a Python module with
     pymavlink's mavgen at build time; no hand-written packing anywhere.
     Message ids 44700-44709 (unused in every dialect pymavlink ships) are ORVS's. Angles in radians in the sensor frame
     (angle_x = atan2(ux, uz), angle_y = atan2(uy, uz)); times in microseconds
     since the sensor's boot. -->
<mavlink>
  <include>common.xml</include>
  <version>2</version>
  <dialect>0</dialect>
  <enums>
    <enum name="ORVS_STATUS_FLAGS" bitmask="true">
      <description>Per-measurement status bits (orvs_fw/core/include/orvs/status.h).</description>
      <entry value="1" name="ORVS_ST_SAT_X"><description>X pair saturated in every stage sampled.</description></entry>
      <entry value="2" name="ORVS_ST_SAT_Y"><description>Y pair saturated in every stage sampled.</description></entry>
      <entry value="4" name="ORVS_ST_NO_SIGNAL_X"><description>X amplitude sum zero or SNR below the minimum.</description></entry>
      <entry value="8" name="ORVS_ST_NO_SIGNAL_Y"><description>Y amplitude sum zero or SNR below the minimum.</description></entry>
      <entry value="16" name="ORVS_ST_OUT_OF_RANGE"><description>Raw ratios outside the calibrated region.</description></entry>
      <entry value="32" name="ORVS_ST_UNCALIBRATED"><description>No valid table: angles from the nominal lens model.</description></entry>
      <entry value="64" name="ORVS_ST_TABLE_CORRUPT"><description>A table was offered and refused.</description></entry>
      <entry value="128" name="ORVS_ST_OVERRUN"><description>Samples missing or late: frame incomplete.</description></entry>
      <entry value="256" name="ORVS_ST_BAD_INPUT"><description>Malformed frame.</description></entry>
      <entry value="512" name="ORVS_ST_CLOCK_FALLBACK"><description>HSE failed; running from HSI.</description></entry>
      <entry value="1024" name="ORVS_ST_SWITCHING"><description>Several beacons, this beacon's message: a beacon switched on or off inside a window of this measurement (the guard comb tripped); that window was left out of every beacon's average on that axis, and the axis is NO_SIGNAL where nothing was left. Dialect version 2.</description></entry>
      <entry value="2048" name="ORVS_ST_FREQ_UNLOCKED"><description>Several beacons, this beacon's message: its frequency is not tracked yet (fitted at the table's nominal); the angles are usable. Dialect version 2.</description></entry>
    </enum>
    <enum name="ORVS_ESTIMATOR">
      <entry value="0" name="ORVS_ESTIMATOR_RECTIFIED"><description>Thesis: mean removal, mean absolute deviation.</description></entry>
      <entry value="1" name="ORVS_ESTIMATOR_LOCKIN"><description>Quadrature lock-in at the tracked beacon frequency.</description></entry>
    </enum>
    <enum name="ORVS_PLAN">
      <entry value="0" name="ORVS_PLAN_THESIS"><description>Pair by pair, 2.1 ms each, stage 2 only when stage 3 saturates.</description></entry>
      <entry value="1" name="ORVS_PLAN_SIMULTANEOUS"><description>X and Y pairs interleaved in one two-cycle window, back to back.</description></entry>
    </enum>
    <enum name="ORVS_TABLE_STATE">
      <entry value="0" name="ORVS_TABLE_NONE"><description>No table stored: uncalibrated.</description></entry>
      <entry value="1" name="ORVS_TABLE_OK"><description>Table loaded and in use.</description></entry>
      <entry value="2" name="ORVS_TABLE_REFUSED"><description>Stored table refused (CRC, version or field of view).</description></entry>
    </enum>
    <enum name="ORVS_TABLE_RESULT">
      <entry value="0" name="ORVS_TABLE_RESULT_OK"><description>Chunk accepted.</description></entry>
      <entry value="1" name="ORVS_TABLE_RESULT_COMMITTED"><description>Whole table received, verified and stored.</description></entry>
      <entry value="2" name="ORVS_TABLE_RESULT_ERR_SEQUENCE"><description>Chunk offset not the expected one; resend from ack offset.</description></entry>
      <entry value="3" name="ORVS_TABLE_RESULT_ERR_SIZE"><description>Size too large or chunk past the announced size.</description></entry>
      <entry value="4" name="ORVS_TABLE_RESULT_ERR_CRC"><description>CRC of the received table does not match.</description></entry>
      <entry value="5" name="ORVS_TABLE_RESULT_ERR_FORMAT"><description>Table does not parse (magic, version, grid).</description></entry>
      <entry value="6" name="ORVS_TABLE_RESULT_ERR_FOV"><description>Table does not fit this sensor's field of view.</description></entry>
      <entry value="7" name="ORVS_TABLE_RESULT_ERR_NO_UPLOAD"><description>Data without a preceding ORVS_TABLE_BEGIN from the same system and component.</description></entry>
      <entry value="8" name="ORVS_TABLE_RESULT_ERR_STORE"><description>Writing the table's flash sector failed.</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="44700" name="ORVS_MEASUREMENT">
      <description>One beacon direction measurement.</description>
      <field type="uint64_t" name="time_usec" units="us">Centre of the measurement's samples, since sensor boot.</field>
      <field type="uint32_t" name="seq">Measurement sequence number.</field>
      <field type="uint32_t" name="status" enum="ORVS_STATUS_FLAGS" display="bitmask">Status bits; angles are usable when no invalid bit is set.</field>
      <field type="float[4]" name="amp">Amplitudes A1x, A2x, A1y, A2y in stage-3-equivalent ADC counts.</field>
      <field type="float" name="xm">Raw X ratio (A1x - A2x) / (A1x + A2x), -1..1.</field>
      <field type="float" name="ym">Raw Y ratio, -1..1.</field>
      <field type="float" name="angle_x" units="rad">Calibrated angle atan2(ux, uz) in the sensor frame.</field>
      <field type="float" name="angle_y" units="rad">Calibrated angle atan2(uy, uz) in the sensor frame.</field>
      <field type="float" name="snr_x">Amplitude SNR of the X pair sum (linear).</field>
      <field type="float" name="snr_y">Amplitude SNR of the Y pair sum (linear).</field>
      <field type="float" name="sigma_x" units="rad">1-sigma of angle_x from the SNR.</field>
      <field type="float" name="sigma_y" units="rad">1-sigma of angle_y from the SNR.</field>
      <field type="float" name="freq_hz" units="Hz">Beacon frequency used by the estimator.</field>
      <field type="float" name="xy_skew_us" units="us">Centre of the Y samples minus centre of the X samples.</field>
      <field type="uint16_t" name="n_samples">Samples used.</field>
      <field type="uint8_t" name="stage_x">Stage used for X: 3, 2, or 0 when saturated.</field>
      <field type="uint8_t" name="stage_y">Stage used for Y: 3, 2, or 0 when saturated.</field>
      <field type="uint8_t" name="estimator" enum="ORVS_ESTIMATOR">Amplitude estimator.</field>
      <field type="uint8_t" name="plan" enum="ORVS_PLAN">Acquisition plan.</field>
      <field type="uint8_t" name="windows">Frames averaged into this measurement.</field>
      <extensions/>
      <field type="uint8_t" name="beacon_id">Id of the beacon measured (ORVS_BCNn_ID of the configured table; 0 with one beacon). Dialect version 2: a MAVLink v2 extension, so version-1 decoders read the message and ignore it.</field>
    </message>
    <message id="44701" name="ORVS_RAW_SAMPLES">
      <description>A chunk of one frame's raw ADC samples, for offline reprocessing. A chunk never spans two segments, so its samples are evenly spaced.</description>
      <field type="uint64_t" name="time_usec" units="us">Frame start, since sensor boot.</field>
      <field type="uint32_t" name="frame_seq">Frame sequence number.</field>
      <field type="uint32_t" name="first_t_ns" units="ns">Time of the chunk's first sample after the frame start.</field>
      <field type="uint32_t" name="period_ns" units="ns">Time between consecutive samples of the chunk.</field>
      <field type="uint16_t" name="first_index">Index of the chunk's first sample in the frame.</field>
      <field type="uint16_t" name="total">Samples in the whole frame.</field>
      <field type="uint8_t" name="count">Valid entries in this chunk (1..64).</field>
      <field type="uint16_t[64]" name="values">Raw 16-bit ADC results.</field>
      <field type="uint8_t[64]" name="channels">ADC channel (1..8) of each value.</field>
    </message>
    <message id="44702" name="ORVS_STATUS">
      <description>Health and configuration, sent at 1 Hz.</description>
      <field type="uint64_t" name="time_usec" units="us">Since sensor boot.</field>
      <field type="uint32_t" name="fw_version">Firmware version, major &lt;&lt; 16 | minor &lt;&lt; 8 | patch.</field>
      <field type="uint32_t" name="table_id">Id of the table in use (0 if none).</field>
      <field type="uint32_t" name="table_crc">CRC-32 of the table in use (0 if none).</field>
      <field type="uint32_t" name="frames">Frames processed since boot.</field>
      <field type="uint32_t" name="measurements">Measurements sent since boot.</field>
      <field type="uint32_t" name="overruns">Frames or loop iterations that overran their budget.</field>
      <field type="uint32_t" name="bad_frames">Malformed sample frames/windows rejected.</field>
      <field type="uint32_t" name="bad_mavlink">Malformed, foreign or refused MAVLink messages received.</field>
      <field type="uint32_t" name="status" enum="ORVS_STATUS_FLAGS" display="bitmask">Sticky status bits (table, clock).</field>
      <field type="float" name="meas_rate_hz" units="Hz">Measurement output rate.</field>
      <field type="float" name="frame_rate_hz" units="Hz">Frame (window) rate.</field>
      <field type="float" name="load" units="%">Loop load: busy time / loop budget.</field>
      <field type="uint8_t" name="estimator" enum="ORVS_ESTIMATOR">Amplitude estimator.</field>
      <field type="uint8_t" name="plan" enum="ORVS_PLAN">Acquisition plan.</field>
      <field type="uint8_t" name="table_state" enum="ORVS_TABLE_STATE">Calibration table state.</field>
    </message>
    <message id="44703" name="ORVS_TABLE_BEGIN">
      <description>Start uploading a calibration table (orvs_fw/core/include/orvs/caltable.h format).</description>
      <field type="uint8_t" name="target_system">System ID.</field>
      <field type="uint8_t" name="target_component">Component ID.</field>
      <field type="uint32_t" name="size" units="bytes">Size of the whole table file.</field>
      <field type="uint32_t" name="crc">CRC-32 of the whole table file (its last four bytes).</field>
      <field type="uint32_t" name="table_id">Table id (as in the table header).</field>
    </message>
    <message id="44704" name="ORVS_TABLE_DATA">
      <description>A chunk of a calibration table: uploaded to the sensor, or sent by it on ORVS_TABLE_READ.</description>
      <field type="uint8_t" name="target_system">System ID.</field>
      <field type="uint8_t" name="target_component">Component ID.</field>
      <field type="uint32_t" name="offset" units="bytes">Offset of data[0] in the table file.</field>
      <field type="uint8_t" name="len">Valid bytes in data (1..200).</field>
      <field type="uint8_t[200]" name="data">Table bytes.</field>
    </message>
    <message id="44705" name="ORVS_TABLE_ACK">
      <description>Sensor's answer to ORVS_TABLE_BEGIN / ORVS_TABLE_DATA.</description>
      <field type="uint32_t" name="offset" units="bytes">Next offset the sensor expects.</field>
      <field type="uint32_t" name="table_id">Table id being uploaded or stored.</field>
      <field type="uint32_t" name="crc">CRC-32 of the stored table (on COMMITTED).</field>
      <field type="uint8_t" name="result" enum="ORVS_TABLE_RESULT">Result.</field>
    </message>
    <message id="44706" name="ORVS_TABLE_READ">
      <description>Request a chunk of the stored calibration table; answered with ORVS_TABLE_DATA (len 0 past the end).</description>
      <field type="uint8_t" name="target_system">System ID.</field>
      <field type="uint8_t" name="target_component">Component ID.</field>
      <field type="uint32_t" name="offset" units="bytes">Offset to read from.</field>
      <field type="uint8_t" name="len">Bytes wanted (1..200).</field>
    </message>
  </messages>
</mavlink>
