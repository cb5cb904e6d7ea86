<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="DeadZone" guid="05bbf1d8-fa18-11f1-a275-02fc00000001" generationTool="PythonFMU 0.7.0" generationDateAndTime="2026-12-17T12:47:30+00:00" variableNamingConvention="structured" description="Input dead-zone with linear or expression branches (Li, Chen, Fu, Sun); adcosim" license="MIT">
	<CoSimulation needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" modelIdentifier="DeadZone" canNotUseMemoryManagementFunctions="true"/>
	<UnitDefinitions>
		<Unit name="1">
			<BaseUnit/>
		</Unit>
		<Unit name="N.m">
			<BaseUnit kg="1" m="2" s="-2"/>
		</Unit>
	</UnitDefinitions>
	<LogCategories>
		<Category name="logStatusWarning" description="Log messages with fmi2Warning status."/>
		<Category name="logStatusDiscard" description="Log messages with fmi2Discard status."/>
		<Category name="logStatusError" description="Log messages with fmi2Error status."/>
		<Category name="logStatusFatal" description="Log messages with fmi2Fatal status."/>
		<Category name="logAll" description="Log all messages."/>
	</LogCategories>
	<DefaultExperiment startTime="0.0" stopTime="20.0" stepSize="0.001"/>
	<ModelVariables>
		<ScalarVariable name="v1" valueReference="0" description="commanded torque of joint 1 (controller output)" causality="input" variability="continuous">
			<Real start="0.0" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="v2" valueReference="1" description="commanded torque of joint 2 (controller output)" causality="input" variability="continuous">
			<Real start="0.0" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="u1" valueReference="2" description="torque delivered to joint 1" causality="output" variability="continuous">
			<Real unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="u2" valueReference="3" description="torque delivered to joint 2" causality="output" variability="continuous">
			<Real unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="b1l" valueReference="4" description="left break point of channel 1, &lt; 0" causality="parameter" variability="fixed">
			<Real start="-0.5" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="b1r" valueReference="5" description="right break point of channel 1, &gt; 0" causality="parameter" variability="fixed">
			<Real start="0.5" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="k1l" valueReference="6" description="slope of the linear left branch of channel 1, &gt; 0" causality="parameter" variability="fixed">
			<Real start="0.5" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="k1r" valueReference="7" description="slope of the linear right branch of channel 1, &gt; 0" causality="parameter" variability="fixed">
			<Real start="1.5" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="b2l" valueReference="8" description="left break point of channel 2, &lt; 0" causality="parameter" variability="fixed">
			<Real start="-2.5" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="b2r" valueReference="9" description="right break point of channel 2, &gt; 0" causality="parameter" variability="fixed">
			<Real start="2.0" unit="N.m"/>
		</ScalarVariable>
		<ScalarVariable name="k2l" valueReference="10" description="slope of the linear left branch of channel 2, &gt; 0" causality="parameter" variability="fixed">
			<Real start="1.5" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="k2r" valueReference="11" description="slope of the linear right branch of channel 2, &gt; 0" causality="parameter" variability="fixed">
			<Real start="2.5" unit="1"/>
		</ScalarVariable>
		<ScalarVariable name="g1l" valueReference="12" description="nonlinear left branch of channel 1 as an expression of v with g1l(b1l) = 0; empty = linear [gap: expression form and check]" causality="parameter" variability="fixed">
			<String start=""/>
		</ScalarVariable>
		<ScalarVariable name="g1r" valueReference="13" description="nonlinear right branch of channel 1 as an expression of v with g1r(b1r) = 0; empty = linear [gap: expression form and check]" causality="parameter" variability="fixed">
			<String start=""/>
		</ScalarVariable>
		<ScalarVariable name="g2l" valueReference="14" description="nonlinear left branch of channel 2 as an expression of v with g2l(b2l) = 0; empty = linear [gap: expression form and check]" causality="parameter" variability="fixed">
			<String start=""/>
		</ScalarVariable>
		<ScalarVariable name="g2r" valueReference="15" description="nonlinear right branch of channel 2 as an expression of v with g2r(b2r) = 0; empty = linear [gap: expression form and check]" causality="parameter" variability="fixed">
			<String start=""/>
		</ScalarVariable>
	</ModelVariables>
	<ModelStructure>
		<Outputs>
			<Unknown index="3" dependencies="1"/>
			<Unknown index="4" dependencies="2"/>
		</Outputs>
		<InitialUnknowns>
			<Unknown index="3"/>
			<Unknown index="4"/>
		</InitialUnknowns>
	</ModelStructure>
</fmiModelDescription>
