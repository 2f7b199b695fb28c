<?xml version="1.0"?>
<mavlink>
  <version>3</version>
  <messages>
    <message id="290" name="ESC_INFO">
      <field type="uint8_t" name="index">i</field>
      <field type="uint64_t" name="time_usec">t</field>
      <field type="uint16_t" name="counter">c</field>
      <field type="uint8_t" name="count">n</field>
      <field type="uint8_t" name="connection_type">ct</field>
      <field type="uint8_t" name="info">in</field>
      <field type="uint16_t[4]" name="failure_flags">f</field>
      <field type="uint32_t[4]" name="error_count">e</field>
      <field type="int16_t[4]" name="temperature">te</field>
    </message>
    <message id="291" name="ESC_STATUS">
      <field type="uint8_t" name="index">i</field>
      <field type="uint64_t" name="time_usec">t</field>
      <field type="int32_t[4]" name="rpm">r</field>
      <field type="float[4]" name="voltage">v</field>
      <field type="float[4]" name="current">c</field>
    </message>
  </messages>
</mavlink>
