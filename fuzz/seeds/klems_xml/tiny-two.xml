<?xml version="1.0" encoding="UTF-8"?>
<WindowElement xmlns="http://windows.lbl.gov" version="1.0">
  <WindowElementType>System</WindowElementType>
  <Optical>
    <Layer>
      <Material><Name>seed</Name></Material>
    <DataDefinition>
      <IncidentDataStructure>Columns</IncidentDataStructure>
      <AngleBasis>
        <AngleBasisName>tiny</AngleBasisName>
        <AngleBasisBlock>
          <Theta>0</Theta>
          <nPhis>1</nPhis>
          <ThetaBounds>
            <LowerTheta>0</LowerTheta>
            <UpperTheta>45</UpperTheta>
          </ThetaBounds>
        </AngleBasisBlock>
        <AngleBasisBlock>
          <Theta>67.5</Theta>
          <nPhis>2</nPhis>
          <ThetaBounds>
            <LowerTheta>45</LowerTheta>
            <UpperTheta>90</UpperTheta>
          </ThetaBounds>
        </AngleBasisBlock>
      </AngleBasis>
    </DataDefinition>
    <WavelengthData>
      <LayerNumber>System</LayerNumber>
      <Wavelength unit="Integral">Visible</Wavelength>
      <WavelengthDataBlock>
        <WavelengthDataDirection>Transmission Front</WavelengthDataDirection>
        <ColumnAngleBasis>tiny</ColumnAngleBasis>
        <RowAngleBasis>tiny</RowAngleBasis>
        <ScatteringDataType>BTDF</ScatteringDataType>
        <ScatteringData>
0.100 0.110 0.120
0.200 0.210 0.220
0.300 0.310 0.320
        </ScatteringData>
      </WavelengthDataBlock>
    </WavelengthData>
    <WavelengthData>
      <LayerNumber>System</LayerNumber>
      <Wavelength unit="Integral">Visible</Wavelength>
      <WavelengthDataBlock>
        <WavelengthDataDirection>Reflection Front</WavelengthDataDirection>
        <ColumnAngleBasis>tiny</ColumnAngleBasis>
        <RowAngleBasis>tiny</RowAngleBasis>
        <ScatteringDataType>BTDF</ScatteringDataType>
        <ScatteringData>
0.100 0.110 0.120
0.200 0.210 0.220
0.300 0.310 0.320
        </ScatteringData>
      </WavelengthDataBlock>
    </WavelengthData>
    </Layer>
  </Optical>
</WindowElement>
